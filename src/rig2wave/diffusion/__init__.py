"""Diffusion stage (needs the ``diffusion`` extra: torch, safetensors).

- ``rig2wave.diffusion.models``: the video UNet (u_theta = UniAnimate, v_theta = R2W), the SD2.1 VAE and
  the OpenCLIP ViT-H-14 encoders, written in plain torch with state_dict keys of the official checkpoints.
- ``rig2wave.diffusion.weights``: loaders for the official files and the rig2wave safetensors folder.
- schedule / sdi / poisson / pipeline: the sampler (Secondary Dynamics Injection, Algorithm 1).
"""
