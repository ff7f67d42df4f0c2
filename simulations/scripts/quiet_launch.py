"""Run a YADE script the way ``yade -n -x script.py ARGS`` does, without YADE's network servers.

    /usr/bin/python3.11 quiet_launch.py /usr/bin/yade -n -j 1 -x script.py job.json

Run as a program, YADE's launcher always opens an XMLRPC server (21000 and up) and a Python prompt
(9000 and up) on every interface. Run with any other ``__name__`` (as when YADE is imported), the same
launcher parses its options, loads YADE and its plugins and sets up the script's globals, but opens
neither server and skips its interactive session. This file runs the launcher so, then the script in
the launcher's globals as its session would (``__name__ == "__main__"``, ``sys.argv == [script,
ARGS...]``, the globals of the ``__main__`` module, a traceback and exit status 1 on an exception, 0
at the end).

It runs under the launcher's own interpreter (its ``#!`` line) and imports nothing of grainlab.
"""

import os
import sys
import traceback
import types


def main() -> None:
    launcher = sys.argv[1]
    sys.argv = [launcher, *sys.argv[2:]]
    sys.path[0] = os.path.dirname(os.path.abspath(launcher))  # as when the launcher is the program
    with open(launcher, encoding="utf-8") as f:
        code = compile(f.read(), launcher, "exec")
    # the launcher and the script share the globals of the module named __main__, where YADE's PyRunner
    # engines look up the functions their commands call
    main_module = types.ModuleType("__main__")
    sys.modules["__main__"] = main_module
    namespace = main_module.__dict__
    namespace.update(__name__="yade_quiet_launch", __file__=launcher, __builtins__=__builtins__)
    exec(code, namespace)  # the launcher has set sys.argv to [script, ARGS...] (its yade.runtime.argv)
    script = sys.argv[0]
    with open(script, encoding="utf-8") as f:
        body = compile(f.read(), script, "exec")
    namespace["__name__"] = "__main__"
    sys.stderr.write(f"Running script {script}\n")
    try:
        exec(body, namespace)
    except SystemExit:
        raise
    except BaseException:
        traceback.print_exc()
        sys.exit(1)
    sys.exit(0)


if __name__ == "__main__":
    main()
