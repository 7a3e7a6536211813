"""Manual-PA: learning 3D part assembly from instruction diagrams (the network, in torch).

Submodules: :mod:`model.config` (JSON configs), :mod:`model.encoders` (PointNet, patch and DINOv2
image encoders), :mod:`model.order` (permutation learning), :mod:`model.pose` (positional
encodings, RoPE decoder, pose head), :mod:`model.losses` (group-aware pose losses and torch
metrics), :mod:`model.data` (cached inputs, padded batches), :mod:`model.train`,
:mod:`model.predict` and :mod:`model.checkpoint`. Import the submodule you need.
"""
