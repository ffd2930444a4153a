"""Dataset construction and fine-tuning of v_theta (``rig2wave dataset``, ``rig2wave train``).

The mask and augmentation modules are numpy only; the training loop needs the ``[train]`` extra.
"""
