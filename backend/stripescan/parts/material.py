"""Surface materials at the laser's wavelength (650 nm).

A material is what the image formation needs to turn laser irradiance into
radiance toward the camera: a diffuse (Lambertian) albedo, a Cook-Torrance
specular lobe, and a scattering tail (subsurface light transport in resin and
plastic, haze of rough metal) that re-emits a fraction of the light at a
distance from where it entered, with an exponential kernel exp(-|d|/l) / (2 l).

Preset values and where they come from (typical handbook figures; the
simulator's job is the right trends, not one laboratory's sample):

- matt ceramic: diffuse albedo ~0.8 (white alumina/glazed-free ceramic, visible
  reflectance 0.75-0.85); volume scattering of polycrystalline alumina, l ~0.1 mm.
- aluminium (machined/stamped): Fresnel F0 ~0.91 at 650 nm (Rakic 1995 optical
  constants), GGX roughness 0.1-0.3, small diffuse part from surface defects.
- stainless steel: F0 ~0.60 at 650 nm (Johnson & Christy-like constants for Fe/Cr
  alloys), roughness ~0.15, weak haze.
- pink / brown resin (filled epoxy/urethane casting resin): diffuse albedo
  ~0.55 / ~0.25 at 650 nm (red light passes pink pigment, is absorbed more by
  brown), a glossy cast surface (dielectric F0 ~0.045 for n ~1.54, GGX roughness
  ~0.08: sharp highlights on curved parts), strong subsurface scattering l 0.2-1 mm.
- glossy white plastic (injection-moulded, painted): albedo ~0.7, F0 0.05, roughness 0.1.
- black plastic (carbon-black ABS): diffuse ~0.01-0.03 (0.009 here), gloss lobe F0 0.04 with
  roughness ~0.35, no useful subsurface light.

Speckle contrast (what this camera records, std / mean of the intensity;
docs/physics.md "Speckle"): the speckled share of the returned light times 0.83,
the pixel integration of a 1.44 px grain (3.75 um pixels, f/8). Surfaces rough
on the wavelength scale (RMS height above ~0.15 um: ground ceramic, stamped
aluminium, machined stainless, textured black plastic) scatter fully developed
speckle; light from the volume (``scatter_fraction``) spreads its paths beyond
the diode's ~0.3 mm coherence length and is not speckled, so dielectrics have
a share of 1 - scatter_fraction, metals (haze is surface scatter) 1:
ceramic 0.54, metals 0.83, black plastic 0.79, white plastic 0.46, brown resin
0.42, pink resin 0.33. Those estimates are NOT the presets yet: the presets keep
the contrasts the shipped BPNN was trained on (0.05, metals 0.15), because at the
estimates its ASW error against Gaussian fitting rises from 1.9 % to 11 % (worst
60 % on dim stripes). Adopting them means retraining the BPNN on the correlated
field first (docs/physics.md, "Speckle"); a manifest can set them already
(``[material] speckle_contrast = 0.54``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any


@dataclass(frozen=True)
class Material:
    """Reflectance of a surface at 650 nm.

    Attributes:
        name: a label for people.
        albedo: diffuse (Lambertian) albedo, 0..1.
        specular_f0: Fresnel reflectance at normal incidence of the specular lobe, 0..1.
        roughness: GGX alpha of the specular lobe (0.02 mirror-like .. 1 very rough).
        scatter_fraction: fraction of the diffusely returned light that leaves the
            surface through the scattering tail instead of at the entry point, 0..1.
        scatter_length_mm: mean distance l of the tail's kernel exp(-|d|/l)/(2l), mm.
        speckle_contrast: contrast (std/mean) of the laser speckle this camera records
            on the surface, 0..1 (1: fully developed, exponential statistics).
    """

    name: str
    albedo: float
    specular_f0: float = 0.04
    roughness: float = 0.3
    scatter_fraction: float = 0.0
    scatter_length_mm: float = 0.2
    speckle_contrast: float = 0.05

    def __post_init__(self) -> None:
        for key in ("albedo", "specular_f0", "scatter_fraction", "speckle_contrast"):
            value = getattr(self, key)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"material.{key} must be within [0, 1], got {value}")
        if not 0.01 <= self.roughness <= 1.0:
            raise ValueError(f"material.roughness must be within [0.01, 1], got {self.roughness}")
        if not 0.001 <= self.scatter_length_mm <= 10.0:
            raise ValueError(
                f"material.scatter_length_mm must be within [0.001, 10], got {self.scatter_length_mm}"
            )



PIXEL_SPECKLE_FACTOR = 0.83
"""1 / sqrt(M): the recorded speckle contrast of a fully developed field, with the
camera's 3.75 um pixel integrating M = 1.44 correlation cells of the 5.4 um grain
(docs/physics.md "Speckle")."""


def physical_speckle_contrast(material: Material) -> float:
    """The speckle contrast this camera would record on ``material``, estimated from
    its optics and surface (docs/physics.md "Speckle"): the speckled share of the
    returned light times :data:`PIXEL_SPECKLE_FACTOR`. Light scattered in a
    dielectric's volume (``scatter_fraction``) outruns the diode's coherence length
    and is not speckled; a metal's (``specular_f0`` >= 0.5) haze is surface scatter,
    all of it speckled. The presets keep lower contrasts (those the shipped BPNN was
    trained on); the sensitivity study (docs/sensitivity.md) scans with these."""
    share = 1.0 if material.specular_f0 >= 0.5 else 1.0 - material.scatter_fraction
    return PIXEL_SPECKLE_FACTOR * share

PRESETS: dict[str, Material] = {
    "matt_ceramic": Material("matt ceramic", albedo=0.80, specular_f0=0.03, roughness=0.6,
                             scatter_fraction=0.35, scatter_length_mm=0.12),
    "aluminum": Material("stamped aluminium", albedo=0.06, specular_f0=0.91, roughness=0.15,
                         scatter_fraction=0.30, scatter_length_mm=0.15, speckle_contrast=0.15),
    "stainless": Material("stainless steel", albedo=0.04, specular_f0=0.60, roughness=0.15,
                          scatter_fraction=0.25, scatter_length_mm=0.12, speckle_contrast=0.15),
    "pink_resin": Material("pink resin", albedo=0.55, specular_f0=0.045, roughness=0.08,
                           scatter_fraction=0.60, scatter_length_mm=0.35),
    "brown_resin": Material("brown resin", albedo=0.25, specular_f0=0.045, roughness=0.08,
                            scatter_fraction=0.50, scatter_length_mm=0.25),
    "black_plastic": Material("black plastic", albedo=0.009, specular_f0=0.04, roughness=0.35,
                              scatter_fraction=0.05, scatter_length_mm=0.05),
    "white_plastic": Material("glossy white plastic", albedo=0.70, specular_f0=0.05, roughness=0.1,
                              scatter_fraction=0.45, scatter_length_mm=0.25),
}

MATERIAL_FIELDS = tuple(f.name for f in fields(Material))


def material_from_spec(spec: dict[str, Any]) -> Material:
    """Build a material from a manifest table: ``preset`` plus optional overrides.

    Raises:
        KeyError: with the offending field name when a field is unknown.
        ValueError: when a value is out of range (the message names the field).
    """
    spec = dict(spec)
    preset = spec.pop("preset", None)
    if preset is not None:
        if preset not in PRESETS:
            raise ValueError(
                f"material.preset: unknown preset {preset!r} (known: {', '.join(sorted(PRESETS))})"
            )
        base = {f: getattr(PRESETS[preset], f) for f in MATERIAL_FIELDS}
    else:
        base = {"name": "custom"}
    for key, value in spec.items():
        if key not in MATERIAL_FIELDS:
            raise KeyError(f"material.{key}")
        base[key] = value
    if "albedo" not in base:
        raise ValueError("material.albedo: required when no preset is given")
    return Material(**base)
