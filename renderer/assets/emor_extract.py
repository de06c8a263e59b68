#!/usr/bin/env python3
"""Writes renderer/assets/emor.json: the mean curve f0 and the first five principal components h1..h5
of the EMoR camera-response basis (Grossberg & Nayar, "Modeling the Space of Camera Response
Functions", IEEE PAMI 26(10), 2004), 1024 samples each, the ones PanoTools/Hugin projects weight
with Ra..Re.

The basis is read, as doubles, from the copy Hugin compiles into libhuginbase (emor.cpp,
(c) 2004 Computer Vision Laboratory, Columbia University, MIT-style licence with sublicense; see
renderer/assets/LICENSE.md). On Debian: `apt-get install hugin-tools`, then
`python3 renderer/assets/emor_extract.py renderer/assets/emor.json`."""
import ctypes
import json
import sys

LIB = '/usr/lib/hugin/libhuginbase.so.0.0'
SAMPLES, STORED, KEPT = 1024, 25, 5

lib = ctypes.CDLL(LIB)
f0 = list((ctypes.c_double * SAMPLES).in_dll(lib, '_ZN9vigra_ext4EMoR2f0E'))
h = list((ctypes.c_double * (STORED * SAMPLES)).in_dll(lib, '_ZN9vigra_ext4EMoR1hE'))
out = {
    'source': 'EMoR basis of Grossberg & Nayar (IEEE PAMI 26(10), 2004), as compiled into Hugin '
              '(src/hugin_base/vigra_ext/emor.cpp, (c) 2004 Computer Vision Laboratory, Columbia '
              'University, MIT-style licence with sublicense): f0 and h1..h5, the curves '
              'PanoTools .pto files weight with Ra..Re, sampled at x = i/1023',
    'generated_by': 'python3 renderer/assets/emor_extract.py renderer/assets/emor.json '
                    '(Debian hugin-tools 2022.0.0, ' + LIB + ')',
    'f0': f0,
    'h': [h[k * SAMPLES:(k + 1) * SAMPLES] for k in range(KEPT)],
}
with open(sys.argv[1] if len(sys.argv) > 1 else 'emor.json', 'w') as f:
    json.dump(out, f, indent=0)
    f.write('\n')
