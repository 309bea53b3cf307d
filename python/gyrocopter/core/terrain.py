"""Digital elevation models (DEM) and terrain profiles.

A ``Terrain`` is a regular grid of ground heights (m) over the local ENU
frame, with vectorised bilinear lookup and profile sampling between pairs of
points (what the knife-edge loss of ``core.propagation`` needs).

Sources:

* ``synthetic``: seeded spectral (fractal, 1/f^beta) synthesis, the default:
  hilly terrain with a given relief and no download.
* ``jacksboro``: the real DEM that matplotlib ships as sample data
  (``jacksboro_fault_dem.npz``, USGS 3 arc-second, Jacksboro fault, TN),
  a window of it placed over the scenario's area.
* ``geotiff``: the field site's DEM (SRTM, a survey) as a GeoTIFF in any
  CRS, projected or geographic, read with rasterio (Debian's
  python3-rasterio, installed by scripts/setup.sh) and resampled onto a
  regular ENU grid about the scenario's geodetic origin.
* ``flat``: constant height (no terrain loss, for tests and baselines).

Heights are relative to the DEM's value at the local origin (0, 0), so that
ENU z (up from the origin's ground) and the DEM share one datum.
"""
from __future__ import annotations

import numpy as np

TERRAIN_TYPES = ("synthetic", "flat", "jacksboro", "geotiff")


class Terrain:
    """Ground height grid.

    Parameters
    ----------
    heights : (ny, nx) array, heights (m); row i at y = y0 + i * resolution,
        column j at x = x0 + j * resolution.
    x0, y0 : ENU coordinates (m) of heights[0, 0].
    resolution_m : grid spacing (m).
    name : label.
    """

    def __init__(self, heights, x0, y0, resolution_m, name="terrain"):
        h = np.ascontiguousarray(heights, dtype=float)   # height() gathers from its ravel
        if h.ndim != 2 or min(h.shape) < 2:
            raise ValueError(f"terrain '{name}': heights must be a 2-D grid of at least 2x2")
        if not np.all(np.isfinite(h)):
            raise ValueError(f"terrain '{name}': heights must be finite")
        if resolution_m <= 0:
            raise ValueError(f"terrain '{name}': resolution_m must be > 0")
        self.heights = h
        self.x0 = float(x0)
        self.y0 = float(y0)
        self.resolution_m = float(resolution_m)
        self.name = name
        self.ny, self.nx = h.shape

    # -- lookup -----------------------------------------------------------
    def height(self, x, y):
        """Ground height (m) at ENU (x, y), bilinear, clamped at the grid edge."""
        u = (np.asarray(x, dtype=float) - self.x0) / self.resolution_m
        v = (np.asarray(y, dtype=float) - self.y0) / self.resolution_m
        u = np.clip(u, 0.0, self.nx - 1.000001, out=u if isinstance(u, np.ndarray) else None)
        v = np.clip(v, 0.0, self.ny - 1.000001, out=v if isinstance(v, np.ndarray) else None)
        j = u.astype(np.intp)
        i = v.astype(np.intp)
        fu = u - j
        fv = v - i
        # flat gathers from the four corner-shifted views of the raveled grid
        # (same values as h[i, j], h[i, j + 1], ...; 2-3x faster than 2-D
        # fancy indexing, which the terrain loss per particle needs)
        i *= self.nx
        i += j
        h = self.heights.ravel()
        nx = self.nx
        h00 = np.take(h, i)
        top = np.take(h[1:], i)
        top -= h00
        top *= fu
        top += h00
        h10 = np.take(h[nx:], i)
        bottom = np.take(h[nx + 1:], i)
        bottom -= h10
        bottom *= fu
        bottom += h10
        bottom -= top
        bottom *= fv
        bottom += top
        return bottom

    def profile(self, x0, y0, x1, y1, n_points=64):
        """Ground heights at ``n_points`` interior points between (x0, y0) and
        (x1, y1) (fractions (i + 1) / (n + 1)), vectorised over paths:
        returns shape (..., n_points)."""
        frac = (np.arange(n_points) + 1.0) / (n_points + 1.0)
        x0 = np.asarray(x0, dtype=float)[..., None]
        y0 = np.asarray(y0, dtype=float)[..., None]
        xs = (np.asarray(x1, dtype=float)[..., None] - x0) * frac
        xs += x0
        ys = (np.asarray(y1, dtype=float)[..., None] - y0) * frac
        ys += y0
        return self.height(xs, ys)

    @property
    def extent(self):
        """(xmin, xmax, ymin, ymax) covered by the grid (m)."""
        return (self.x0, self.x0 + (self.nx - 1) * self.resolution_m,
                self.y0, self.y0 + (self.ny - 1) * self.resolution_m)

    @property
    def relief_m(self):
        """Highest minus lowest grid height (m)."""
        return float(self.heights.max() - self.heights.min())

    def _zero_at_origin(self):
        self.heights = self.heights - float(self.height(0.0, 0.0))
        return self

    def __repr__(self):
        return (f"Terrain({self.name!r}, {self.nx}x{self.ny} @ {self.resolution_m:g} m, "
                f"relief {self.relief_m:.1f} m)")

    # -- construction -------------------------------------------------------
    @classmethod
    def flat(cls, area, resolution_m=None):
        """Height 0 everywhere: a 2x2 grid over ``area`` (lookups clamp at its
        edges, so it is flat beyond the area too). ``resolution_m`` is ignored."""
        xmin, xmax, ymin, ymax = area
        span = max(xmax - xmin, ymax - ymin, 1.0)
        return cls(np.zeros((2, 2)), xmin, ymin, span, name="flat")

    @classmethod
    def synthetic(cls, area, seed=0, resolution_m=10.0, relief_m=60.0,
                  spectral_exponent=3.2, margin_m=100.0):
        """Seeded fractal terrain over ``area`` plus a margin.

        Spectral synthesis: white Gaussian noise shaped in the 2-D Fourier
        domain by |k|^(-beta/2), so the height power spectrum falls as
        |k|^-beta (beta ~ 3 gives natural-looking rolling hills; larger is
        smoother). The result is scaled so highest minus lowest = relief_m.
        """
        if relief_m < 0:
            raise ValueError("terrain: relief_m must be >= 0")
        xmin, xmax, ymin, ymax = area
        x0, y0 = xmin - margin_m, ymin - margin_m
        nx = int(np.ceil((xmax - xmin + 2 * margin_m) / resolution_m)) + 1
        ny = int(np.ceil((ymax - ymin + 2 * margin_m) / resolution_m)) + 1
        rng = np.random.default_rng(seed)
        # synthesise on a 2x larger periodic grid and crop, so opposite
        # edges of the area are not forced to match
        big_y, big_x = 2 * ny, 2 * nx
        ky = np.fft.fftfreq(big_y)[:, None]
        kx = np.fft.rfftfreq(big_x)[None, :]
        k = np.hypot(kx, ky)
        k[0, 0] = 1.0
        amplitude = k ** (-spectral_exponent / 2.0)
        amplitude[0, 0] = 0.0
        spectrum = (rng.standard_normal(amplitude.shape)
                    + 1j * rng.standard_normal(amplitude.shape)) * amplitude
        field = np.fft.irfft2(spectrum, s=(big_y, big_x))[:ny, :nx]
        span = field.max() - field.min()
        heights = field * (relief_m / span) if span > 0 else np.zeros_like(field)
        return cls(heights, x0, y0, resolution_m, name=f"synthetic(seed={seed})")._zero_at_origin()

    @classmethod
    def jacksboro(cls, area, row=150, col=150, relief_scale=1.0):
        """A window of matplotlib's sample DEM (jacksboro_fault_dem.npz) over ``area``.

        The DEM is a 3 arc-second grid (about 75 m x 93 m at 36.6 N); it is
        resampled to a square grid of its mean spacing with the window's
        lower-left corner at grid (row, col) (counted from the DEM's south-west
        corner) placed at (xmin, ymin) minus
        one cell. ``relief_scale`` scales the heights (1 = real).
        """
        from matplotlib import cbook  # matplotlib is a Debian dependency
        with np.load(cbook.get_sample_data("jacksboro_fault_dem.npz", asfileobj=False)) as dem:
            # the file's first row is the northern edge (its "ymin" is the
            # larger latitude); flip so that row index grows northward like y
            elevation = dem["elevation"].astype(float)[::-1]
            dlat = float(dem["dy"])
            dlon = float(dem["dx"])
            lat_mid = 0.5 * (float(dem["ymin"]) + float(dem["ymax"]))
        spacing_y = dlat * 111_320.0
        spacing_x = dlon * 111_320.0 * np.cos(np.radians(lat_mid))
        spacing = 0.5 * (spacing_x + spacing_y)
        xmin, xmax, ymin, ymax = area
        nx = int(np.ceil((xmax - xmin) / spacing)) + 3
        ny = int(np.ceil((ymax - ymin) / spacing)) + 3
        if row < 0 or col < 0 or row + ny > elevation.shape[0] or col + nx > elevation.shape[1]:
            raise ValueError(f"terrain: jacksboro window (row={row}, col={col}, {ny}x{nx} cells) "
                             f"does not fit the {elevation.shape} DEM; choose a smaller area or "
                             f"other row/col")
        window = elevation[row:row + ny, col:col + nx] * relief_scale
        return cls(window, xmin - spacing, ymin - spacing, spacing,
                   name=f"jacksboro(row={row}, col={col})")._zero_at_origin()

    @classmethod
    def from_geotiff(cls, path, area, origin, resolution_m=10.0, margin_m=None):
        """The DEM of a GeoTIFF resampled onto ENU about ``origin``.

        ``area`` (xmin, xmax, ymin, ymax) is covered with a margin (default
        a tenth of its larger side) at ``resolution_m``; every grid node is
        taken to geodetic coordinates (core.frames.enu_to_geodetic), then to
        the raster's CRS (rasterio.warp.transform, so projected and
        geographic rasters both work) and interpolated bilinearly between
        pixel centres. The raster must cover the whole grid with valid
        data; raises ImportError without rasterio, ValueError naming the
        file otherwise.
        """
        try:
            import rasterio  # Debian's python3-rasterio
            from rasterio.warp import transform as warp_transform
        except ImportError as exc:
            raise ImportError(f"terrain: reading GeoTIFF {path} needs rasterio "
                              f"(apt-get install python3-rasterio)") from exc
        from scipy.ndimage import map_coordinates

        from .frames import enu_to_geodetic
        lat0, lon0, alt0 = (float(v) for v in origin)
        xmin, xmax, ymin, ymax = (float(v) for v in area)
        margin = 0.1 * max(xmax - xmin, ymax - ymin) if margin_m is None else float(margin_m)
        xs = np.arange(xmin - margin, xmax + margin + 0.5 * resolution_m, resolution_m)
        ys = np.arange(ymin - margin, ymax + margin + 0.5 * resolution_m, resolution_m)
        gx, gy = np.meshgrid(xs, ys)
        lat, lon, _ = enu_to_geodetic(gx.ravel(), gy.ravel(), np.zeros(gx.size), lat0, lon0, alt0)
        try:
            src = rasterio.open(path)
        except (rasterio.errors.RasterioIOError, OSError) as exc:
            raise ValueError(f"terrain: cannot read GeoTIFF {path}: {exc}") from None
        with src:
            if src.crs is None:
                raise ValueError(f"terrain: GeoTIFF {path} has no coordinate reference system")
            band = src.read(1, masked=True).astype(float).filled(np.nan)
            px, py = warp_transform("EPSG:4326", src.crs, lon, lat)
            inv = ~src.transform
            cols, rows = inv * (np.asarray(px), np.asarray(py))
        # pixel (row, col) holds the value at its centre: index - 0.5
        rows, cols = np.asarray(rows) - 0.5, np.asarray(cols) - 0.5
        inside = (rows >= 0) & (rows <= band.shape[0] - 1) & (cols >= 0) & (cols <= band.shape[1] - 1)
        heights = np.full(rows.shape, np.nan)
        heights[inside] = map_coordinates(band, [rows[inside], cols[inside]], order=1,
                                          mode="nearest", prefilter=False)
        missing = ~np.isfinite(heights)
        if missing.any():
            raise ValueError(f"terrain: GeoTIFF {path} does not cover the scenario's area with valid "
                             f"data ({missing.mean():.0%} of the grid, area {tuple(area)} m + "
                             f"{margin:.0f} m margin about lat {lat0}, lon {lon0})")
        return cls(heights.reshape(gx.shape), xs[0], ys[0], resolution_m,
                   name=f"geotiff({path})")._zero_at_origin()


def load_terrain(spec, area, seed=0, origin=None):
    """Build a Terrain from a scenario's ``terrain`` mapping.

    ``spec`` keys: ``type`` (one of TERRAIN_TYPES) and the type's keyword
    arguments (see the Terrain constructors). ``seed`` is used by
    ``synthetic`` when the spec has none; ``origin`` (lat_deg, lon_deg,
    alt_m) places a ``geotiff`` DEM.
    """
    spec = dict(spec or {"type": "flat"})
    kind = spec.pop("type", "synthetic")
    spec.pop("profile_points", None)
    if kind == "flat":
        return Terrain.flat(area, **spec)
    if kind == "synthetic":
        spec.setdefault("seed", seed)
        return Terrain.synthetic(area, **spec)
    if kind == "jacksboro":
        return Terrain.jacksboro(area, **spec)
    if kind == "geotiff":
        path = spec.pop("path")
        if origin is None:
            raise ValueError(f"terrain: GeoTIFF {path} needs the scenario's geodetic origin")
        return Terrain.from_geotiff(path, area, origin, **spec)
    raise ValueError(f"terrain: unknown type {kind!r}; use one of {TERRAIN_TYPES}")
