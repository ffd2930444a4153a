"""Configuration of the reconstruction stage (one dataclass, validated once)."""

from __future__ import annotations

from dataclasses import dataclass

from rig2wave.config import check_range
from rig2wave.errors import ConfigError


@dataclass
class ReconstructConfig:
    """Parameters of :func:`rig2wave.reconstruct.reconstruct` and :func:`reconstruct_multiview`.

    Lengths given as a fraction are fractions of the character's height (scale free);
    ``*_vox`` lengths are in voxels.
    """

    #: Voxels along the longer side of the character's bounding box (the grid is isotropic).
    grid_resolution: int = 128
    #: Multiplies the round half-thickness (1 = circular cross-sections, a disc -> a sphere).
    depth_scale: float = 0.85
    #: Soft cap on the half-thickness, t <- cap * tanh(t / cap), as a fraction of the height
    #: (stops wide torsos and skirts from ballooning); 0 disables the cap. 0.18 keeps torsos round
    #: from the side (depth / width at the chest 0.63-0.78 on char1-3 and the example; 0.1 gave 0.44-0.63).
    thickness_cap: float = 0.18
    #: Gaussian smoothing of the thickness map (voxels); removes creases where balls meet.
    smooth_sigma_vox: float = 1.0
    #: Hair Layering Modeling: thickness of the hair shell over the body (fraction of height).
    hair_thickness: float = 0.03
    #: Gap kept between the hair and the body surfaces, in voxels (they stay disjoint).
    hair_gap_vox: float = 0.6
    #: Radius of the morphological closing that completes the body under thin hair strands
    #: (fraction of height).
    body_close: float = 0.03
    #: Components with fewer faces than this are dropped (marching-cubes crumbs).
    min_component_faces: int = 24
    #: Texture dilation beyond the silhouette (pixels), so edge texels never see background.
    texture_pad_px: int = 6
    #: SDI masks are dilated by this radius outside the silhouette before back-projection
    #: (the paper's code uses a 9x9 kernel, i.e. radius 4).
    sdi_dilate_px: int = 4
    #: Voxels along each side of the multi-view reconstruction cube.
    multiview_resolution: int = 128
    #: Arms drawn over the torso (crossed, a hand on it, hanging drawn against its sides) get their own surfaces
    #: in front of a torso completed behind them (reconstruct.limbs); False inflates them with the torso.
    separate_arms: bool = True

    def validate(self) -> "ReconstructConfig":
        w = "reconstruct"
        if not isinstance(self.grid_resolution, int) or not isinstance(self.multiview_resolution, int):
            raise ConfigError(f"{w}.grid_resolution and {w}.multiview_resolution must be integers")
        check_range(w, "grid_resolution", self.grid_resolution, 24, 1024)
        check_range(w, "multiview_resolution", self.multiview_resolution, 24, 512)
        check_range(w, "depth_scale", self.depth_scale, 0.05, 3.0)
        check_range(w, "thickness_cap", self.thickness_cap, 0.0, 1.0)
        check_range(w, "smooth_sigma_vox", self.smooth_sigma_vox, 0.0, 10.0)
        check_range(w, "hair_thickness", self.hair_thickness, 0.001, 0.3)
        check_range(w, "hair_gap_vox", self.hair_gap_vox, 0.0, 5.0)
        check_range(w, "body_close", self.body_close, 0.0, 0.3)
        check_range(w, "min_component_faces", self.min_component_faces, 0, 10**6)
        check_range(w, "texture_pad_px", self.texture_pad_px, 0, 64)
        check_range(w, "sdi_dilate_px", self.sdi_dilate_px, 0, 64)
        if not isinstance(self.separate_arms, bool):
            raise ConfigError(f"{w}.separate_arms must be true or false, not {self.separate_arms!r}")
        return self
