"""Confirmation clips: a tag's channel as a receiver would sound (WAV) and its spectrogram (PNG).

    gyrocopter clip RECORDING --tag 2 --at 41.5            # 5 s of tag 2 from receiver time 41.5 s
    gyrocopter clip RECORDING --pulses PULSES.csv          # each tag's first detection

Writes tag<N>_<time>s.wav (8 kS/s mono, the carrier heard as a 1 kHz beep,
as on a tracking receiver in CW/SSB mode) and .png (the channel +- 3 kHz)
to DIR (-o, default <recording folder>/clip/), and clips.json listing them.
With --pulses (a pulses.csv of `gyrocopter detect` / `replay`), one clip per
tag starting 1 s before its first detected pulse. Nothing is overwritten
without --force. The tag carriers come from the recording's metadata
(gyrocopter:tag_freqs) unless --tags.
"""
from __future__ import annotations

import csv
import json
import os

from . import options

LEAD_S = 1.0          # a first-detection clip starts this long before the pulse


def add_arguments(p):
    p.add_argument("recording", metavar="RECORDING",
                   help="SigMF recording (folder, base path, .sigmf-meta or .sigmf-data)")
    p.add_argument("--tag", type=options.integer(0, 63), default=None,
                   help="the tag (index in the carriers) to clip (with --at)")
    p.add_argument("--at", type=options.number(0.0), default=None, metavar="S",
                   help="receiver time (s from the recording's start) the clip begins at")
    p.add_argument("--pulses", type=options.existing_file, default=None, metavar="CSV",
                   help="pulses.csv: one clip per tag from its first detection")
    p.add_argument("--duration", type=options.number(0.2, 60.0), default=5.0,
                   help="clip length (s, default 5)")
    p.add_argument("--tags", type=options.numbers(lo=0.0, lo_open=True), metavar="F1,F2,...",
                   help="comma-separated tag carriers in Hz (default: the metadata's)")
    options.add_output(p, "<recording folder>/clip/")
    p.add_argument("--force", action="store_true", help="overwrite existing clips")
    options.add_quiet_json(p)


def first_detections(path, n_tags):
    """{tag: receiver time of its first detected pulse} from a pulses.csv."""
    first = {}
    with open(path, newline="") as f:
        for i, row in enumerate(csv.DictReader(f)):
            try:
                tag, t = int(row["tag"]), float(row["time"])
            except (KeyError, TypeError, ValueError):
                raise ValueError(f"{path}: row {i + 2}: expected numeric 'tag' and 'time' "
                                 "columns") from None
            if row.get("detected", "True") not in ("True", "true", "1"):
                continue
            if 0 <= tag < n_tags and (tag not in first or t < first[tag]):
                first[tag] = t
    return first


def make_clip(rec, tag, start_s, seconds, out_dir, force):
    """One WAV + PNG of ``tag`` from ``start_s``; returns its record."""
    from ..analysis.clip import AUDIO_RATE, channel_audio, channel_spectrogram, plot_clip, write_wav
    from ..core.files import refuse_overwrite
    from ..recordings.sigmf_io import read_sigmf_samples
    start = max(0, int(round(start_s * rec.samp_rate)))
    if start >= rec.n_samples:
        raise ValueError(f"--at {start_s:g} s is past the recording's end "
                         f"({rec.n_samples / rec.samp_rate:.1f} s)")
    iq = read_sigmf_samples(rec.meta_path, start, int(round(seconds * rec.samp_rate)))
    carrier = rec.tag_freqs[tag]
    name = f"tag{tag}_{start / rec.samp_rate:.1f}s"
    wav, png = (os.path.join(out_dir, name + ext) for ext in (".wav", ".png"))
    for path in (wav, png):
        refuse_overwrite(path, force, "--force", what="a clip")
    write_wav(wav, channel_audio(iq, rec.samp_rate, rec.center_freq, carrier), AUDIO_RATE)
    times, freqs, power = channel_spectrogram(iq, rec.samp_rate, rec.center_freq, carrier)
    label = (rec.tag_names[tag] if rec.tag_names and tag < len(rec.tag_names) else f"tag{tag}")
    plot_clip(times + start / rec.samp_rate, freqs, power, png,
              f"{label} {carrier / 1e6:.4f} MHz from {start / rec.samp_rate:.1f} s")
    return {"tag": tag, "carrier_hz": carrier, "start_s": start / rec.samp_rate,
            "seconds": len(iq) / rec.samp_rate, "wav": wav, "png": png}


def run(args) -> int:
    from ..recordings.recording import open_recording
    rec = open_recording(args.recording, tag_freqs=args.tags)
    if not rec.tag_freqs:
        raise ValueError(f"{args.recording}: no tag carriers in the metadata; give --tags")
    if args.pulses is None and (args.tag is None or args.at is None):
        raise ValueError("give --tag N --at S, or --pulses CSV for the first detections")
    if args.tag is not None and args.tag >= len(rec.tag_freqs):
        raise ValueError(f"--tag {args.tag}: the recording has {len(rec.tag_freqs)} tags")
    out_dir = args.output or options.beside_recording(rec.directory, "clip")
    if args.pulses is not None:
        starts = {tag: max(0.0, t - LEAD_S)
                  for tag, t in sorted(first_detections(args.pulses, len(rec.tag_freqs)).items())
                  if args.tag is None or tag == args.tag}
        if not starts:
            raise ValueError(f"{args.pulses}: no detected pulse of the tags asked for")
    else:
        starts = {args.tag: args.at}
    os.makedirs(out_dir, exist_ok=True)
    clips = [make_clip(rec, tag, t, args.duration, out_dir, args.force)
             for tag, t in starts.items()]
    listing = os.path.join(out_dir, "clips.json")
    tmp = listing + ".tmp"
    with open(tmp, "w") as f:
        json.dump({"recording": rec.meta_path, "clips": clips}, f, indent=1)
    os.replace(tmp, listing)
    for c in clips:
        print(f"tag{c['tag']} {c['carrier_hz'] / 1e6:.4f} MHz from {c['start_s']:.1f} s: "
              f"{c['wav']}, {c['png']}")
    if args.json:
        print(json.dumps({"output": out_dir, "clips": clips}))
    return 0
