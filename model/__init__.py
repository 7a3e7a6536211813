"""Manual-PA: learning 3D part assembly from instruction diagrams (the network, in torch).

Submodules: :mod:`model.config` (JSON configs), :mod:`model.encoders` (PointNet, patch and DINOv2
image encoders), :mod:`model.order` (permutation learning), :mod:`model.pose` (positional
encodings, RoPE decoder, pose head), :mod:`model.losses` (group-aware pose losses and torch
metrics), :mod:`model.torch_pose` (pose maths, the torch twin of :mod:`assembly_sim.pose`),
:mod:`model.data` (cached inputs, padded batches), :mod:`model.stages` (the training stages),
:mod:`model.train` (the run; its pieces :mod:`model.loop`, :mod:`model.steps`,
:mod:`model.run_folder`, :mod:`model.distributed`), :mod:`model.predict` and
:mod:`model.checkpoint`. Import the submodule you need.
"""
