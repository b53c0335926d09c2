"""Run every command the README shows, as written, in a checkout, and report exit code and time.

    python tests/helpers/readme_commands.py --list                      # what it found, numbered, with its class
    python tests/helpers/readme_commands.py --tree /tmp/clone --json out.json [--long] [--only REGEX]
    python tests/helpers/readme_commands.py --table out.json            # one markdown row per command

Commands come from the README's fenced code blocks (lines starting with ``optnav``, ``make``,
``.venv/bin/python`` or an environment assignment; ``\\`` continuations joined, ``# …`` comments
dropped) and from its inline code spans that start with ``optnav `` (the results tables'
"command" column). Each runs through ``bash -c`` in the checkout with ``.venv/bin`` first on PATH
and ``OPTNAV_DATA`` set to the shared data folder, so it runs as a user would type it there.

Classes: ``template`` commands hold a placeholder a user fills in (``DIR``, ``HOST``,
``STUDY.toml``, ``[--option …]``, ``…``) and are listed, not run, as are inline ``mention`` spans
(a sub-command or an option named in a sentence, e.g. ``optnav sweep``, ``optnav run paper-gps
--force``); ``long`` ones (model training, full sweeps, the study scripts, and the commands that
read what they write) run only with ``--long``; an ``expect-2`` command is one the README shows
failing on purpose (its next line in the block is an ``optnav: error:`` line), so exit 2 is its
pass. Each ``optnav run`` starts on a fresh folder (see :func:`_clear_run_folder`). Run it in a
checkout beside ``shared/`` (the README's ``../shared/data`` paths), e.g. ``/work/NAME``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from repo_paths import ROOT

START = re.compile(r"^(optnav\b|make\b|\.venv/bin/python\b|[A-Z_]+=\S*\s+\S)")
TEMPLATE = re.compile(r"\bDIR\b|\bHOST\b|STUDY\.toml|my_study\.toml|\[--|…|\bIMAGE\b|\bN\b|\bKEY=VALUE\b|\bSCENARIO\b|\bW\.pt\b|<|=[A-Z]\b|--out [A-Z]\b")
SUBCOMMAND_ONLY = re.compile(r"^optnav( -[qv])?( [a-z-]+){0,2}$|^optnav .* --(force|waypoints|dashboard|show)$")  # a mention of a sub-command or option, not a command
LONG = re.compile(
    r"perception train|perception dataset .*--n 2000|reproduce_paper|error_budget\.py|tune_pure_pursuit\.py"
    r"|tune_kill_resume|(sweep|tune) studies/\S+\.toml --out \S+\s*$|(sweep|tune) studies/\S+\.toml --out \S+ --n-trials"
    r"|calibrate_field|make test\b|run tracker-comparison"
)


def _strip_comment(line: str) -> str:
    """Drop a trailing ``# comment`` (outside quotes; the README's commands quote no ``#``)."""
    out, quote = [], None
    for i, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            break
        out.append(ch)
    return "".join(out).strip()


def extract(text: str) -> list[dict]:
    """Every command in the README text, in order, each once: {cmd, line, source, cls}."""
    found: list[dict] = []
    seen: set[str] = set()

    def add(cmd: str, line: int, source: str, expect: int = 0) -> None:
        cmd = re.sub(r"\s+", " ", cmd).strip()
        if not cmd or cmd in seen:
            return
        seen.add(cmd)
        cls = "template" if TEMPLATE.search(cmd) else "long" if LONG.search(cmd) else "run"
        if source == "inline" and cls == "run" and SUBCOMMAND_ONLY.match(cmd) and not re.match(r"^optnav (run|scenarios|bench) [^-\s]\S*$|^optnav --\S+$", cmd):
            cls = "mention"
        found.append({"cmd": cmd, "line": line, "source": source, "cls": cls, "expect": expect})

    for m in re.finditer(r"^```[^\n]*\n(.*?)^```", text, re.S | re.M):
        first = text.count("\n", 0, m.start(1)) + 1
        lines = m.group(1).splitlines()
        i = 0
        while i < len(lines):
            start, cur = i, lines[i]
            while cur.rstrip().endswith("\\") and i + 1 < len(lines):
                i += 1
                cur = cur.rstrip()[:-1] + " " + lines[i].strip()
            cmd = _strip_comment(cur.strip())
            nxt = lines[i + 1].strip() if i + 1 < len(lines) else ""
            if START.match(cmd):
                add(cmd, first + start, "block", 2 if nxt.startswith("optnav: error:") else 0)
            i += 1
    for m in re.finditer(r"`((?:[A-Z_]+=\S+ )?optnav [^`]+)`", text):
        add(m.group(1), text.count("\n", 0, m.start()) + 1, "inline")
    # a command that reads what a long one writes (its --out) is long too: it cannot run without it
    made = [o for c in found if c["cls"] == "long" for o in re.findall(r"--out (\S+)", c["cmd"])]
    for c in found:
        if c["cls"] == "run" and "--dry-run" not in c["cmd"] and any(re.search(rf"(^|\s){re.escape(o)}(\s|$)", c["cmd"]) for o in made):
            c["cls"] = "long"
    return found


def _clear_run_folder(cmd: str, tree: Path) -> None:
    """An ``optnav run`` refuses a folder that holds an earlier run (``--force`` replaces it): the
    README lists several runs into one folder (a command, then its shorthand in a table), so the
    audit starts each run on a fresh folder; inputs that later commands read are never run folders."""
    import shutil

    m = re.match(r"^(?:\S+=\S+ )*optnav(?: -[qv])? run (\S+)(.*)$", cmd)
    if not m:
        return
    o = re.search(r"--out (\S+)", m.group(2))
    out = tree / (o.group(1) if o else f"results/{Path(m.group(1)).stem}")
    if out.is_dir() and (out / "metrics.json").exists():
        shutil.rmtree(out)


def run_all(cmds: list[dict], tree: Path, timeout: float) -> list[dict]:
    env = dict(os.environ)
    env["PATH"] = f"{tree / '.venv' / 'bin'}:{env['PATH']}"
    env.setdefault("OPTNAV_DATA", str((ROOT.parent / "shared" / "data").resolve()))
    out = []
    for k, c in enumerate(cmds):
        _clear_run_folder(c["cmd"], tree)
        t0 = time.monotonic()
        try:
            p = subprocess.run(["bash", "-c", c["cmd"]], cwd=tree, env=env, capture_output=True, text=True, timeout=timeout)
            rc, tail = p.returncode, (p.stderr or p.stdout).strip().splitlines()[-1:] or [""]
        except subprocess.TimeoutExpired:
            rc, tail = "timeout", [f"still running after {timeout:.0f} s"]
        row = dict(c, rc=rc, ok=rc == c["expect"], seconds=round(time.monotonic() - t0, 1), last_line=tail[0][:200])
        out.append(row)
        print(f"[{k + 1}/{len(cmds)}] rc={rc} {row['seconds']:7.1f}s  {c['cmd'][:110]}", flush=True)
    return out


def table(rows: list[dict]) -> str:
    lines = ["| line | command | rc | ok | s |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['line']} | `{r['cmd']}` | {r.get('rc', r['cls'])} | {'yes' if r.get('ok') else 'no'} | {r.get('seconds', '')} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md")
    ap.add_argument("--tree", type=Path, default=ROOT, help="checkout to run in (with its .venv)")
    ap.add_argument("--list", action="store_true", help="list the commands and their class, run nothing")
    ap.add_argument("--long", action="store_true", help="also run the long commands (training, full sweeps, studies)")
    ap.add_argument("--only", help="run only commands matching this regular expression")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per command [s]")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--table", type=Path, help="print the markdown table of a results JSON and exit")
    a = ap.parse_args(argv)
    if a.table:
        print(table(json.loads(a.table.read_text())))
        return 0
    cmds = extract(a.readme.read_text())
    if a.list:
        for k, c in enumerate(cmds, 1):
            print(f"{k:3d} {c['cls']:8s} L{c['line']:<5d} {c['cmd']}")
        return 0
    todo = [c for c in cmds if c["cls"] == "run" or (a.long and c["cls"] == "long")]
    if a.only:
        todo = [c for c in todo if re.search(a.only, c["cmd"])]
    rows = run_all(todo, a.tree.resolve(), a.timeout)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    bad = [r for r in rows if not r["ok"]]
    print(f"{len(rows) - len(bad)} of {len(rows)} as expected" + "".join(f"\n  FAILED rc={r['rc']} L{r['line']}: {r['cmd']}\n    {r['last_line']}" for r in bad))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
