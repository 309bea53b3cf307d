"""A complete simulated recording: SigMF IQ + MAVLink tlog + ground truth.

``generate_recording(scenario, out_dir)`` is what ``gyrocopter simulate``
runs. Layout of ``out_dir``:

* ``recording.sigmf-meta`` / ``recording.sigmf-data``: IQ (recordings/sigmf_io.py)
* ``recording.tlog``: vehicle telemetry (recordings/tlog_io.py)
* ``truth.json``, ``pulses.csv``, ``tracks.csv``: ground truth (recordings/truth.py)
* ``scenario.yaml``: the scenario file used

Receiver time 0 is the first IQ sample, at ``scenario.start_time`` (UTC).
Nothing existing is overwritten unless ``force``; the error names the file
and ``allow``, the caller's own way to permit it (``--force`` for the CLI).
"""
from __future__ import annotations

import os
import shutil
import time

import numpy as np
import yaml

from ..core.files import refuse_overwrite, write_text_atomic
from ..core.scenario import check_cost
from ..core.validate import positive
from .iq_level import IQSynthesizer
from .pulse_level import PulseLevelSimulator
from ..recordings.sigmf_io import RECORDER, SigMFWriter
from ..recordings.tlog_io import write_tlog
from .vehicle import scenario_lean
from ..recordings.truth import pulse_table, track_table, write_truth
from .vehicle import scripted_track

BASENAME = "recording"


def recording_paths(out_dir):
    base = os.path.join(out_dir, BASENAME)
    return {"meta": base + ".sigmf-meta", "data": base + ".sigmf-data", "tlog": base + ".tlog",
            "truth": os.path.join(out_dir, "truth.json"),
            "pulses_csv": os.path.join(out_dir, "pulses.csv"),
            "tracks_csv": os.path.join(out_dir, "tracks.csv"),
            "scenario": os.path.join(out_dir, "scenario.yaml")}


def check_writable(out_dir, force=False, allow="force=True"):
    """Raise FileExistsError if out_dir already holds a recording and not force."""
    for p in recording_paths(out_dir).values():
        refuse_overwrite(p, force, allow, what="a recording")


def generate_recording(scenario, out_dir, duration_s=None, datatype=None, force=False,
                       chunk_s=1.0, progress=None, rng_seed=None, iq=True, allow="force=True"):
    """Simulate the scenario's scripted mission and write the recording.

    ``progress``: None, or a callable(samples_done, samples_total) (the CLI
    passes a tqdm updater). Returns a summary dict (paths, counts, timings).
    """
    t_start = time.perf_counter()
    duration = positive("duration (s)", scenario.duration_s if duration_s is None else duration_s)
    rx = scenario.receiver
    datatype = datatype or rx.sample_format
    # memory and time estimated from the keys before anything is made (ScenarioError)
    check_cost(scenario.replace(duration_s=duration), iq=iq)
    os.makedirs(out_dir, exist_ok=True)
    check_writable(out_dir, force, allow)
    paths = recording_paths(out_dir)
    seed = scenario.seed if rng_seed is None else rng_seed
    iq_seq, noise_seq = np.random.SeedSequence([seed, 3]).spawn(2)

    track = scripted_track(scenario, duration)
    sim = PulseLevelSimulator(scenario, rng=np.random.default_rng(noise_seq))
    # pulses whose samples fall inside the recording
    margin = max(t.pulse_width_s for t in scenario.tags)
    batch = sim.simulate(0.0, duration - margin, track)
    table = pulse_table(batch, sim, rx.samp_rate)
    keep = table["sample_start"] >= 0
    batch = {k: v[keep] for k, v in batch.items()}
    table = {k: np.asarray(v)[keep] for k, v in table.items()}
    t_sim = time.perf_counter()

    n_total = int(round(duration * rx.samp_rate))
    summary = {"duration_s": duration, "samples": n_total if iq else 0, "datatype": datatype,
               "pulses_emitted": int(np.count_nonzero(batch["emitted"])),
               "pulses_detectable": int(np.count_nonzero(batch["detected"])),
               "paths": paths}
    summary["detection_rate"] = summary["pulses_detectable"] / max(1, summary["pulses_emitted"])

    if iq:
        synth = IQSynthesizer(scenario, rng=np.random.default_rng(iq_seq))
        synth.add_batch(batch, sim)
        writer = SigMFWriter(paths["meta"], rx.samp_rate, rx.center_freq, scenario.start_epoch,
                             datatype=datatype, force=force, allow=allow,
                             description=f"gr-gyrocopter simulation of scenario "
                                         f"'{scenario.name}': {scenario.description}".strip(),
                             hw="simulated B200mini-like receiver, 2-element H antenna",
                             geolocation=(scenario.origin.lat_deg, scenario.origin.lon_deg,
                                          scenario.origin.alt_m),
                             recorder=f"{RECORDER} simulate",
                             extra_global={"gyrocopter:rssi_offset_db": rx.full_scale_dbm,
                                           "gyrocopter:tag_freqs": scenario.tag_freqs,
                                           "gyrocopter:tag_names": [t.name for t in scenario.tags],
                                           "gyrocopter:mount_offset_deg":
                                               float(scenario.antenna.mount_offset_deg),
                                           "gyrocopter:antenna_pattern": str(scenario.antenna.pattern),
                                           "gyrocopter:origin": {
                                               "lat_deg": scenario.origin.lat_deg,
                                               "lon_deg": scenario.origin.lon_deg,
                                               "alt_m": scenario.origin.alt_m}})
        with writer:
            for i in np.flatnonzero(batch["emitted"]):
                tag = int(batch["tag"][i])
                carrier = float(table["carrier_hz"][i])
                bw = 2.0 / batch["width_s"][i]
                writer.annotate(table["sample_start"][i], table["sample_count"][i],
                                carrier - bw / 2, carrier + bw / 2, scenario.tags[tag].name,
                                tag=tag, rssi_db=round(float(batch["rssi_db"][i]), 3),
                                true_bearing=round(float(batch["true_bearing"][i]), 5),
                                detectable=bool(batch["detected"][i]))
            chunk = max(1, int(round(chunk_s * rx.samp_rate)))
            for n0 in range(0, n_total, chunk):
                n = min(chunk, n_total - n0)
                writer.write(synth.render(n0, n))
                if progress is not None:
                    progress(n0 + n, n_total)
        summary["clipped_values"] = writer.n_clipped
    t_iq = time.perf_counter()

    summary["tlog_messages"] = write_tlog(
        paths["tlog"], track, (scenario.origin.lat_deg, scenario.origin.lon_deg,
                               scenario.origin.alt_m), scenario.start_epoch, force=force,
        lean=scenario_lean(scenario))
    info = {
        "scenario": scenario.name, "scenario_source": scenario.source,
        "start_time": scenario.start_time, "start_epoch": scenario.start_epoch,
        "duration_s": duration, "samp_rate": rx.samp_rate, "center_freq": rx.center_freq,
        "datatype": datatype, "tag_freqs": scenario.tag_freqs,
        "tag_names": [t.name for t in scenario.tags],
        "rssi_offset_db": rx.full_scale_dbm, "noise_dbm": rx.noise_dbm(),
        "sensitivity_dbm": [rx.sensitivity_for(t.pulse_width_s) for t in scenario.tags],
        "mount_offset_deg": scenario.antenna.mount_offset_deg,
        "origin": {"lat_deg": scenario.origin.lat_deg, "lon_deg": scenario.origin.lon_deg,
                   "alt_m": scenario.origin.alt_m},
        "area": scenario.area.as_tuple(), "detection_rate": summary["detection_rate"],
        "files": {k: os.path.basename(v) for k, v in paths.items()},
    }
    write_truth(out_dir, info, table, track_table(sim, duration), force=force, allow=allow)
    if os.path.isfile(scenario.source):
        if os.path.abspath(scenario.source) != os.path.abspath(paths["scenario"]):
            shutil.copyfile(scenario.source, paths["scenario"])
    else:
        write_text_atomic(paths["scenario"], yaml.safe_dump(scenario.to_dict(), sort_keys=False))
    t_end = time.perf_counter()
    summary["timing_s"] = {"pulse_level": t_sim - t_start, "iq": t_iq - t_sim,
                           "tlog_truth": t_end - t_iq, "total": t_end - t_start}
    return summary
