"""Where a checkpoint's time goes, run inside YADE (bench/README.md, "Checkpoints of an impact case"):

    yade -n -j 1 -x bench/yade/scene_save_cost.py SCENE DIR

SCENE read back (a layer, say), then saved into DIR compressed (.yade.gz, as a checkpoint is) and
not (.yade), twice each, and each file's sha256 taken as the checkpoint's manifest takes it. Prints
one JSON line per save: the format, seconds to save, seconds to hash, the file's size.
"""
import hashlib
import json
import os
import sys
import time

scene, out = sys.argv[1], sys.argv[2]
O.load(scene)
os.makedirs(out, exist_ok=True)
for name in ("scene.yade.gz", "scene.yade") * 2:
    path = os.path.join(out, name)
    t0 = time.time()
    O.save(path)
    save_s = time.time() - t0
    t0 = time.time()
    with open(path, "rb") as f:
        hashlib.sha256(f.read()).hexdigest()
    print("SCENE_SAVE " + json.dumps({"format": name.split(".", 1)[1], "save_s": save_s, "sha256_s": time.time() - t0,
                                      "bytes": os.path.getsize(path), "bodies": len(O.bodies),
                                      "contacts": O.interactions.countReal()}))
    os.remove(path)
os.rmdir(out)
