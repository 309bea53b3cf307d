"""Antenna gain patterns G_r(Phi) (paper eq. 1, the h_A term of eq. 2).

A pattern maps the relative bearing Phi of a source (rad, clockwise from the
antenna boresight, see core.frames) to a gain in dB. Tables are resampled once
onto a uniform grid so that a lookup is two array indexings and one
multiply-add: the particle filter evaluates it for every particle and window
element (10^4 particles x m per update).

The default table is the 2-element H antenna of the GyroCopter paper's group
(data/antenna/h_antenna.csv, from AdelaideAuto-IDLab/ConservationBots, MIT
licence, copyright 2023 Fei Chen).
"""
from __future__ import annotations

import csv
import os

import numpy as np

from .paths import DEFAULT_PATTERN, data_path

TWO_PI = 2.0 * np.pi


class AntennaPattern:
    """Azimuth gain pattern on a uniform grid over [0, 2 pi).

    Parameters
    ----------
    gain_db : array, gains at ``k * 2 pi / len(gain_db)``, k = 0..len-1.
    name : label for reports.
    """

    def __init__(self, gain_db, name="pattern"):
        g = np.asarray(gain_db, dtype=float)
        if g.ndim != 1 or g.size < 8:
            raise ValueError(f"antenna pattern '{name}': need a 1-D table of at least 8 gains")
        if not np.all(np.isfinite(g)):
            raise ValueError(f"antenna pattern '{name}': gains must be finite")
        self.name = name
        self.table = g
        self.n = g.size
        self._scale = self.n / TWO_PI
        # one extra element closes the circle for interpolation
        self._ext = np.append(g, g[0])
        # derivative table (dB/rad), central differences on the circle
        step = TWO_PI / self.n
        self._dtable = (np.roll(g, -1) - np.roll(g, 1)) / (2.0 * step)
        self._dext = np.append(self._dtable, self._dtable[0])

    # -- construction ---------------------------------------------------
    @classmethod
    def from_csv(cls, path, column="azimuth_gain_db", grid_points=3600):
        """Load a table with columns ``angle_deg`` and ``column`` (dB).

        The angles need not be uniform or unique; the table is sorted,
        averaged where angles repeat and resampled on ``grid_points``.
        """
        if not os.path.isfile(path):
            raise FileNotFoundError(f"antenna pattern file not found: {path}")
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames is None or "angle_deg" not in reader.fieldnames \
                    or column not in reader.fieldnames:
                raise ValueError(f"antenna pattern file {path}: needs columns "
                                 f"'angle_deg' and '{column}', has {reader.fieldnames}")
            rows = [(float(r["angle_deg"]), float(r[column])) for r in reader]
        if len(rows) < 8:
            raise ValueError(f"antenna pattern file {path}: fewer than 8 rows")
        ang_deg = np.array([r[0] for r in rows])
        gain = np.array([r[1] for r in rows])
        n = len(rows)
        uniform_deg = np.arange(n) * 360.0 / n
        if np.all(np.diff(ang_deg) >= 0) and np.max(np.abs(ang_deg - uniform_deg)) <= 0.05 + 1e-9:
            # a uniform table whose angles were printed rounded to 0.1 deg (the
            # bundled ones: 5000 rows, 0.072 deg apart): use the exact grid, or
            # the rounding would bend the slope dG/dPhi by up to ~10 %
            ang_deg = uniform_deg
        ang = np.radians(ang_deg) % TWO_PI
        order = np.argsort(ang, kind="stable")
        ang, gain = ang[order], gain[order]
        uniq, inv = np.unique(np.round(ang, 9), return_inverse=True)
        g_u = np.bincount(inv, weights=gain) / np.bincount(inv)
        grid = np.arange(grid_points) * TWO_PI / grid_points
        g = np.interp(grid, uniq, g_u, period=TWO_PI)
        return cls(g, name=os.path.basename(path))

    @classmethod
    def omni(cls, gain_db=0.0, n=360):
        """Isotropic pattern (the omni antenna of the dual-antenna baseline)."""
        return cls(np.full(n, float(gain_db)), name="omni")

    @classmethod
    def cardioid(cls, front_to_back_db=10.0, max_gain_db=0.0, n=3600):
        """Analytic cardioid-like pattern with a given front-to-back ratio."""
        phi = np.arange(n) * TWO_PI / n
        r = 10.0 ** (-front_to_back_db / 20.0)
        amp = (1.0 + r) / 2.0 + (1.0 - r) / 2.0 * np.cos(phi)
        return cls(max_gain_db + 20.0 * np.log10(amp), name=f"cardioid{front_to_back_db:g}dB")

    @classmethod
    def load(cls, spec=None):
        """A pattern from a spec: None/'default' (the H antenna), 'omni',
        'cardioid', a bundled name ('h_antenna_ideal') or a CSV path."""
        if spec is None or spec == "" or spec == "default":
            return cls.from_csv(DEFAULT_PATTERN)
        if isinstance(spec, AntennaPattern):
            return spec
        if spec == "omni":
            return cls.omni()
        if spec == "cardioid":
            return cls.cardioid()
        bundled = data_path("antenna", f"{spec}.csv")
        if os.path.isfile(bundled):
            return cls.from_csv(bundled)
        return cls.from_csv(spec)

    # -- evaluation -----------------------------------------------------
    def gain_db(self, phi):
        """G_r(Phi) in dB for relative bearings phi (rad, any range), vectorised."""
        u = np.asarray(phi, dtype=float) * self._scale
        u = np.mod(u, self.n)
        i = np.minimum(u.astype(np.intp), self.n - 1)
        frac = u - i
        return self._ext[i] + frac * (self._ext[i + 1] - self._ext[i])

    __call__ = gain_db

    def dgain_db(self, phi):
        """dG_r/dPhi in dB per radian (for Jacobians / the CRLB)."""
        u = np.mod(np.asarray(phi, dtype=float) * self._scale, self.n)
        i = np.minimum(u.astype(np.intp), self.n - 1)
        frac = u - i
        return self._dext[i] + frac * (self._dext[i + 1] - self._dext[i])

    @property
    def max_gain_db(self):
        return float(self.table.max())

    def front_to_back_db(self):
        """G(0) - G(pi)."""
        return float(self.gain_db(0.0) - self.gain_db(np.pi))

    def __repr__(self):
        return f"AntennaPattern({self.name!r}, {self.n} points, max {self.max_gain_db:.2f} dB)"
