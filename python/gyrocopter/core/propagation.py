"""Radio propagation: log-distance path loss and ITU knife-edge terrain loss.

The received power of a tag pulse (dBm at the antenna port) in this project is

    P_rx = P - 10 n log10(d / d0) + G_r(Phi) - A_d + w,    w ~ N(0, sigma^2)

that is the paper's eq. (rssi_meas) plus a terrain term: ``A_d`` is the
diffraction loss of the most significant obstruction on the terrain profile
between tag and receiver, from the ITU approximation the paper uses
(paper eq. (terrainloss), ITU-R P.530 section 2.2):

    A_d = -20 h / F1 + 10 dB,   F1 = 17.3 sqrt(d1 d2 / (f L))  [m]

with ``h`` the clearance of the path above the obstruction (m, negative when
the obstruction rises above the line of sight), ``d1, d2`` the distances from
the ends to the obstruction and ``L = d1 + d2`` (km), ``f`` in GHz. The
approximation is used where it is positive, i.e. for clearances below
0.5 F1; with more clearance there is no loss. Everything here is vectorised
over arrays of paths; no GNU Radio.
"""
from __future__ import annotations

import numpy as np


def log_distance_db(power_dbm, pathloss_n, distance_m, ref_distance_m=1.0):
    """Received power (dBm, isotropic antenna, no terrain) at ``distance_m``.

    Paper eq. (rssi_meas) without the antenna term:
    ``P - 10 n log10(d / d0)``. Distances inside ``d0`` are clamped to ``d0``
    (the model's reference point: the power does not keep rising inside it).
    """
    d = np.maximum(np.asarray(distance_m, dtype=float), ref_distance_m)
    return power_dbm - 10.0 * pathloss_n * np.log10(d / ref_distance_m)


def fresnel_radius_m(d1_m, d2_m, freq_hz):
    """Radius of the first Fresnel zone (m) at distances d1, d2 from the ends.

    Paper eq. (terrainloss): F1 = 17.3 sqrt(d1 d2 / (f L)), d1, d2, L in km and
    f in GHz. Zero at the ends of the path.
    """
    d1 = np.asarray(d1_m, dtype=float) / 1e3
    d2 = np.asarray(d2_m, dtype=float) / 1e3
    length = np.maximum(d1 + d2, 1e-12)
    return 17.3 * np.sqrt(np.maximum(d1 * d2, 0.0) / ((freq_hz / 1e9) * length))


def knife_edge_loss_db(clearance_m, fresnel_m):
    """ITU approximate diffraction loss A_d = -20 h / F1 + 10 dB, floored at 0.

    ``clearance_m`` is h (negative when the obstruction is above the line of
    sight); paper eq. (terrainloss). A clearance of 0.5 F1 or more costs
    nothing; grazing (h = 0) costs 10 dB; every further F1/2 of blockage 10 dB.
    """
    h = np.asarray(clearance_m, dtype=float)
    f1 = np.maximum(np.asarray(fresnel_m, dtype=float), 1e-9)
    return np.maximum(10.0 - 20.0 * h / f1, 0.0)


def profile_terrain_loss_db(ground_m, tx_height_m, rx_height_m, length_m, freq_hz):
    """Knife-edge loss of the most significant obstruction on terrain profiles.

    Parameters
    ----------
    ground_m : array (..., k) of terrain heights at k equally spaced interior
        points of each path (fractions (i + 1) / (k + 1), i = 0..k-1, from the
        transmitter); ends excluded.
    tx_height_m, rx_height_m : heights (m, same datum) of the two ends, (...).
    length_m : horizontal path lengths (m), (...).
    freq_hz : carrier frequency (Hz), scalar or (...).

    Returns the loss in dB (>= 0), shape (...). "Most significant" is the
    profile point with the smallest normalised clearance h / F1, the point
    that gives the largest A_d (paper eq. (terrainloss)).
    """
    ground = np.asarray(ground_m, dtype=float)
    k = ground.shape[-1]
    frac = (np.arange(k) + 1.0) / (k + 1.0)
    tx = np.asarray(tx_height_m, dtype=float)[..., None]
    rx = np.asarray(rx_height_m, dtype=float)
    length = np.maximum(np.asarray(length_m, dtype=float), 1e-6)
    f = np.asarray(freq_hz, dtype=float)
    # With d1 = frac L, d2 = (1 - frac) L the Fresnel radius separates:
    # F1 = 17.3 sqrt(frac (1 - frac)) sqrt(L / f) (fresnel_radius_m), so the
    # smallest h / F1 is min_k(h_k / sqrt(frac_k (1 - frac_k))) / (17.3 sqrt(L / f)):
    # one pass over the profile points instead of five (the particle filter's
    # exact RSSI model evaluates this for every particle, sim.pulse_level).
    clearance = (rx[..., None] - tx) * frac        # line of sight above the tag end ...
    clearance += tx                                # ... plus the tag's height
    clearance -= ground
    clearance *= 1.0 / np.sqrt(frac * (1.0 - frac))
    worst = clearance.min(axis=-1) / (17.3 * np.sqrt((length / 1e3) / (f / 1e9)))
    return np.maximum(10.0 - 20.0 * worst, 0.0)


# paths per block in terrain_loss_db: 512 paths x 48 points of float64 keep
# the temporaries in a 2 MB L2 cache (measured 3-4x faster than one block of
# 10,000 particles)
TERRAIN_BLOCK_PATHS = 512


def terrain_loss_db(terrain, tx_m, ty_m, tx_height_m, rx_m, ry_m, rx_height_m, freq_hz,
                    n_points=48):
    """Knife-edge terrain loss (dB) of paths over a DEM, vectorised over paths.

    ``terrain`` (core.terrain.Terrain) is sampled at ``n_points`` interior
    points of each horizontal path from (tx, ty) to (rx, ry)
    (``Terrain.profile``) and the loss is ``profile_terrain_loss_db`` of that
    profile with end heights ``tx_height_m`` and ``rx_height_m`` (same datum
    as the DEM). Every argument but ``terrain`` and ``n_points`` broadcasts
    to one shape of paths; the result has that shape. This is the terrain
    term of the pulse-level simulator's received power
    (``PulseLevelSimulator.received_power_dbm``) and so also of the exact
    RSSI model the ideal baseline's particle filter uses; it is evaluated in
    blocks of ``TERRAIN_BLOCK_PATHS`` paths so that the (paths x n_points)
    temporaries stay in cache (one particle-filter update of 10,000
    particles: about 9 ms instead of 60-80 ms unblocked).
    """
    args = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in
                                 (tx_m, ty_m, tx_height_m, rx_m, ry_m, rx_height_m, freq_hz)))
    shape = args[0].shape
    tx, ty, tz, rx, ry, rz, f = (a.ravel() for a in args)
    length = np.hypot(rx - tx, ry - ty)
    out = np.empty(tx.size)
    for s in range(0, tx.size, TERRAIN_BLOCK_PATHS):
        b = slice(s, s + TERRAIN_BLOCK_PATHS)
        ground = terrain.profile(tx[b], ty[b], rx[b], ry[b], n_points)
        out[b] = profile_terrain_loss_db(ground, tz[b], rz[b], length[b], f[b])
    return out.reshape(shape)


def thermal_noise_dbm(noise_figure_db, bandwidth_hz):
    """Noise power kTB F (dBm) in a bandwidth, at 290 K: -174 dBm/Hz + NF + 10 log10 B."""
    return -173.977 + noise_figure_db + 10.0 * np.log10(bandwidth_hz)
