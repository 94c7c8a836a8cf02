#!/usr/bin/env python3
"""A copy of a synth folder without one camera, by links: the recording and the rig lose it, the
truth and the other cameras' frames are the same files. The dropped camera's angle is then a view
that no solve was fitted to (`tomofluid eval --table-angles` at that angle scores it), as in
docs/BENCHMARKS.md, "How many sweeps a round, and which tiles to hold back".

Usage: tools/bench/drop_camera.py SYNTH DIR/synth [--camera cam1]
       then PRESETS=... tools/bench/recon_protocol.sh 10 DIR (PHOTONS=N for a sensor recording)
Needs: PyYAML.
"""
import argparse
import os

import yaml


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('synth')
    p.add_argument('out')
    p.add_argument('--camera', default='cam1')
    a = p.parse_args()
    recording = os.path.join(a.synth, 'recording')
    os.makedirs(os.path.join(a.out, 'recording'), exist_ok=True)
    for path, key in ((os.path.join(a.synth, 'rig.yaml'), 'rig.yaml'),
                      (os.path.join(recording, 'recording.yaml'), 'recording/recording.yaml')):
        with open(path) as f:
            doc = yaml.safe_load(f)
        names = [c['name'] for c in doc['cameras']]
        if a.camera not in names:
            raise SystemExit(f'{path}: no camera {a.camera!r} (has {", ".join(names)})')
        doc['cameras'] = [c for c in doc['cameras'] if c['name'] != a.camera]
        with open(os.path.join(a.out, key), 'w') as f:
            yaml.safe_dump(doc, f, default_flow_style=None, sort_keys=False)
    links = [(os.path.join(a.synth, 'truth'), os.path.join(a.out, 'truth'))]
    for entry in sorted(os.listdir(recording)):
        if entry != a.camera and os.path.isdir(os.path.join(recording, entry)):
            links.append((os.path.join(recording, entry), os.path.join(a.out, 'recording', entry)))
    for src, dst in links:
        if not os.path.lexists(dst):
            os.symlink(os.path.abspath(src), dst)
    print(f'{a.out}: {a.synth} without {a.camera}')


if __name__ == '__main__':
    main()
