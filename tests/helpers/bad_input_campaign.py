"""Run the bad-input campaign as child processes against a source tree and print one row per case
(exit code, stderr lines, what it said, whether it wrote), then the verdict counts: refused
cleanly / not clean / traceback / silent exit 0 / damaged files / hang / controls.

    python tests/helpers/bad_input_campaign.py --tree . --check                          # exit 1 unless all clean
    python tests/helpers/bad_input_campaign.py --tree . --json after.json --summary-json summary.json
    python tests/helpers/bad_input_campaign.py --tree /work/main --json before.json      # the old behaviour
    python tests/helpers/bad_input_campaign.py --table before.json after.json            # before → after
    python tests/helpers/bad_input_campaign.py --tree . --json after.json --before before.json --report docs/results/bad_input_campaign.md

The cases: the named ones of ``tests/helpers/bad_input_cases.py`` (each a fresh ``python -m optnav.cli``
subprocess) and the generated families of ``tests/helpers/bad_input_families.py`` (every scenario key,
sweep and study key, command option, file read and file written; each a child forked from this
process after ``optnav.cli`` is imported: the same ``main`` and the same one-line rule, without
the 2 s of imports a case; ``--spawn`` runs them as subprocesses too). Run as root where a
tmpfs can be mounted, the ``tmpfs`` cases fill a real 2 MiB disk in a private mount namespace;
elsewhere they are reported as skipped (the simulated ENOSPC cases run everywhere).

Each command runs with an 8 GiB address-space limit (the huge-size cases would otherwise take
the machine's memory) and its case's timeout; a killed run is reported as a hang.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path

from bad_input_cases import CASES, make_fixtures, substitute  # this folder is on sys.path: the script's own
from repo_paths import HELPERS, ROOT

LIMIT_AS = 8 * 2**30
FAULTED = (f"import sys; sys.path.insert(0, {str(HELPERS)!r}); import bad_input_cases as b; b.inject_forever(sys.argv[1]); "
           "from optnav.cli import main; sys.exit(main(sys.argv[2:]))")
FULL_MIB = 2  # the tmpfs that the tmpfs cases fill
FREE_KIB = 24  # what is left free on it: a run starts writing, then the disk is full


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT_AS, LIMIT_AS))


def tree(path: Path) -> dict[str, tuple[int, float]]:
    """Every file under ``path`` (links not followed) with its size and mtime, and every folder
    (``name/``); the lock files a run or sweep holds its folder with (``*.lock``, empty when
    released) aside."""
    out = {}
    for root, dirs, files in os.walk(path):
        for d in dirs:  # a folder counts by its presence (its mtime moves with a lock file inside)
            out[str((Path(root) / d).relative_to(path)) + "/"] = (0, 0.0)
        for f in files:
            p = Path(root) / f
            if p.name.endswith(".lock") or p.is_symlink():
                continue
            try:
                st = p.stat()
            except OSError:
                continue
            out[str(p.relative_to(path))] = (st.st_size, st.st_mtime)
    return out


# ------------------------------------------------------------------------------ a real full disk


def private_tmpfs(tmp: Path, fx: dict) -> bool:
    """Mount a FULL_MIB tmpfs at ``tmp/full`` in a mount namespace of this process's own (root
    only), put the earlier outputs the tmpfs cases keep on it (a run, a checkpoint), and fill it
    to FREE_KIB. False where that cannot be done (not root, no CAP_SYS_ADMIN)."""
    import ctypes

    if os.geteuid() != 0:
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.unshare(0x00020000) != 0:  # CLONE_NEWNS: the mount is seen by this process and its children only
        return False
    full = tmp / "full"
    full.mkdir(exist_ok=True)
    ok = subprocess.run(["mount", "--make-rprivate", "/"], capture_output=True).returncode == 0 and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={FULL_MIB}m", "optnav-full", str(full)], capture_output=True).returncode == 0
    if not ok:
        return False
    shutil.copytree(fx["a_run"], full / "a_run", symlinks=True)
    shutil.copy(fx["a_checkpoint"], full / "earlier.pt")
    with open(full / "filler", "wb") as f:  # fill the disk, then give back FREE_KIB
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError:
            pass
    size = (full / "filler").stat().st_size
    os.truncate(full / "filler", max(size - FREE_KIB * 1024, 0))
    fx["full"] = full
    return True


# ------------------------------------------------------------------------------ fixtures and imports


def fixtures_in_child(tmp: Path, needs: set[str]) -> dict:
    """:func:`make_fixtures` in a forked child, its paths back as JSON: torch (the checkpoints)
    is imported there, not here, since a child forked from a process whose torch has started its
    thread pools can deadlock."""
    path = tmp.parent / "fixtures.json"
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            fx = make_fixtures(tmp, needs)
            path.write_text(json.dumps({k: str(v) for k, v in fx.items()}))
            code = 0
        except BaseException:  # noqa: BLE001 - reported by the parent's exit check
            traceback.print_exc()
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit("the fixtures could not be made (traceback above)")
    return {k: Path(v) for k, v in json.loads(path.read_text()).items()}


def warm_imports() -> None:
    """Import what every case needs once, here, so that a forked child starts warm (torch stays
    out: each child that needs it imports its own)."""
    from optnav.cli import build_parser
    from optnav.experiments import run_experiment  # noqa: F401
    from optnav.scenario import load_scenario

    build_parser()
    load_scenario("default")
    if "torch" in sys.modules:
        print("note: torch was imported before forking; cases that use it may deadlock", file=sys.stderr)


# ------------------------------------------------------------------------------ one case


def _child(case, argv: list[str], fx: dict, out_path: Path, err_path: Path, cwd: Path) -> None:
    """In a forked child: stdout and stderr to files, the limits and fault, then ``optnav argv``
    as ``python -m optnav.cli`` would run it (an uncaught exception: its traceback, exit 1)."""
    import warnings

    rc = 1
    try:
        os.setpgid(0, 0)
        for fd, p in ((1, out_path), (2, err_path)):
            os.dup2(os.open(p, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), fd)
        os.chdir(cwd)
        _limit()
        warnings.resetwarnings()  # as a fresh interpreter: the default filters, nothing shown yet
        warnings.simplefilter("default")
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        warnings.filterwarnings("ignore", category=PendingDeprecationWarning)
        warnings.filterwarnings("ignore", category=ImportWarning)
        warnings.filterwarnings("ignore", category=ResourceWarning)
        import bad_input_cases as b

        if case.fault:
            b.inject_forever(case.fault)
        try:
            if argv[:1] == ["--library"]:
                rc = b.run_library(argv[1], fx)
            else:
                from optnav.cli import main

                rc = main(argv)
            rc = int(rc or 0)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except BaseException:  # noqa: BLE001 - what the interpreter would print
            traceback.print_exc()
            rc = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(rc)


def _forked(case, argv: list[str], fx: dict, tmp: Path) -> tuple[object, str, str]:
    out_p, err_p = tmp.parent / f".{case.id[:80]}.out", tmp.parent / f".{case.id[:80]}.err"
    pid = os.fork()
    if pid == 0:
        _child(case, argv, fx, out_p, err_p, tmp)
    deadline = time.monotonic() + case.timeout
    rc: object = "timeout"
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            rc = os.waitstatus_to_exitcode(status)
            break
        time.sleep(0.01)
    else:
        os.killpg(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    texts = []
    for p in (out_p, err_p):
        texts.append(p.read_text(errors="replace") if p.exists() else "")
        p.unlink(missing_ok=True)
    return rc, texts[1], texts[0]


def _spawned(case, argv: list[str], env: dict, tmp: Path) -> tuple[object, str, str]:
    head = ([sys.executable, "-c", FAULTED, case.fault] if case.fault else [sys.executable, "-m", "optnav.cli"])
    if argv[:1] == ["--library"]:
        head = [sys.executable, "-c", f"import sys, json; sys.path.insert(0, {str(HELPERS)!r}); import bad_input_cases as b; "
                "from pathlib import Path; sys.exit(b.run_library(sys.argv[1], {k: Path(v) for k, v in json.loads(sys.argv[2]).items()}))"]
        argv = [argv[1], json.dumps({k: str(v) for k, v in env["_fx"].items()})]
    env = {k: v for k, v in env.items() if k != "_fx"}
    try:
        if case.signal:
            return _signalled(case, [*head, *argv], env, tmp)
        p = subprocess.run([*head, *argv], capture_output=True, text=True, env=env, timeout=case.timeout, preexec_fn=_limit, cwd=tmp)
        return p.returncode, p.stderr, p.stdout
    except subprocess.TimeoutExpired as exc:
        err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        return "timeout", err, ""


def _signalled(case, cmd: list[str], env: dict, tmp: Path) -> tuple[object, str, str]:
    """Start ``cmd``, wait for a staged folder (``.*.staged-*``) under ``tmp``, then send SIGTERM."""
    proc = subprocess.Popen(cmd, env=env, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_limit)
    deadline = time.monotonic() + case.timeout
    while time.monotonic() < deadline and proc.poll() is None and not list(tmp.rglob(".*staged-*")):
        time.sleep(0.05)
    time.sleep(0.3)
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        return "timeout", err, out
    return proc.returncode, err, out


def run_case(case, fx, tmp: Path, tree_src: str, fork: bool, texts: dict[str, str]) -> dict:
    out = tmp / f"out-{case.id}"
    files = dict(fx)
    if case.id in texts:  # a generated sweep or study file
        files["study_toml"] = tmp / f"study-{case.id}.toml"
        files["study_toml"].write_text(texts[case.id])
    argv = substitute(case.argv, files, out)
    before = tree(tmp)
    env = {**os.environ, "PYTHONPATH": tree_src, "_fx": files}
    env.pop("PYTHONWARNINGS", None)
    t0 = time.perf_counter()
    rc, err, out_text = _forked(case, argv, files, tmp) if fork and not case.signal else _spawned(case, argv, env, tmp)
    wall = time.perf_counter() - t0
    lines = [ln for ln in err.splitlines() if ln.strip()]
    after = tree(tmp)
    mine = tuple(m for m in (f"out-{case.id}", f"study-{case.id}", case.may_leave) if m)
    new = sorted(k for k in set(after) - set(before) if not k.startswith(mine))
    changed = sorted(k for k in before if k in after and after[k] != before[k])
    gone = sorted(k for k in before if k not in after and not k.startswith(mine))
    left = sorted(k for k in set(after) - set(before) if k.startswith(f"out-{case.id}"))
    for p_ in sorted(tmp.glob(f"out-{case.id}*")) + sorted(tmp.glob(f"study-{case.id}*")):  # clean up for the next case
        shutil.rmtree(p_, ignore_errors=True) if p_.is_dir() and not p_.is_symlink() else p_.unlink()
    for p_ in sorted(tmp.rglob(".*staged-*")):
        shutil.rmtree(p_, ignore_errors=True)
    return {
        "id": case.id, "cls": case.cls, "rc": rc, "wall_s": round(wall, 2), "stderr_lines": len(lines),
        "traceback": "Traceback (most recent call last)" in err, "first": lines[0][:2000] if lines else "",
        "last": lines[-1][:300] if lines else "",
        "stdout_tail": out_text.strip().splitlines()[-1][:200] if out_text.strip() else "",
        "written": (new + changed + gone)[:5], "n_written": len(new) + len(changed) + len(gone),
        "n_damaged": len(changed) + len(gone), "n_out": len(left), "mode": "fork" if fork and not case.signal else "subprocess",
    }


def summary(r: dict) -> str:
    if r.get("skipped"):
        return f"skipped ({r['skipped']})"
    if r["rc"] == "timeout":
        what = f"killed after {r['wall_s']:.0f} s"
    elif r["traceback"]:
        what = f"traceback ({r['stderr_lines']} lines): {r['last']}"
    elif r["rc"] == 0:
        what = "accepted, exit 0" + (f": {r['stdout_tail']}" if r["stdout_tail"] else "")
    else:
        what = r["first"] if r["stderr_lines"] <= 1 else f"{r['stderr_lines']} lines: {r['first']}"
    wrote = f"; wrote {r['n_written']} file(s)" if r["n_written"] else ""
    return f"{r['rc']} — {what}{wrote}".replace("|", "\\|")


BAD = ("not clean", "traceback", "silent exit 0", "damaged files", "hang", "control changed")


def all_cases(named_only: bool = False):
    """The named cases, then the generated families (and the generated study files' texts)."""
    if named_only:
        return list(CASES), {}
    from bad_input_families import generated_cases

    gen, texts = generated_cases()
    return [*CASES, *gen], texts


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tree", default=str(ROOT), help="source tree to put on PYTHONPATH (default: this checkout)")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--summary-json", help="write the verdict counts (and the ids of every bad one) here")
    ap.add_argument("--only", action="append", help="case id (repeatable)")
    ap.add_argument("--family", action="append", help="only the cases whose class or id starts with this (repeatable)")
    ap.add_argument("--named-only", action="store_true", help="only the named cases of bad_input_cases.py")
    ap.add_argument("--spawn", action="store_true", help="every case a fresh subprocess (slow), not a forked child")
    ap.add_argument("--verbose", action="store_true", help="print every case's row, not only the bad ones")
    ap.add_argument("--check", action="store_true", help="exit 1 unless every bad input was refused cleanly")
    ap.add_argument("--table", nargs=2, metavar=("BEFORE", "AFTER"), help="print the before → after table")
    ap.add_argument("--report", help="write this run's stamped results page (Markdown) here")
    ap.add_argument("--before", help="with --report: an earlier run's --json, for the before → after counts and table")
    a = ap.parse_args()
    tree_src = str(Path(a.tree).resolve())
    sys.path.insert(0, tree_src)  # the forked children run this tree's code
    os.environ["PYTHONPATH"] = tree_src
    cases, texts = all_cases(a.named_only)
    if a.table:
        before = {r["id"]: r for r in json.loads(Path(a.table[0]).read_text())}
        after = {r["id"]: r for r in json.loads(Path(a.table[1]).read_text())}
        print("| case | before | after |\n|---|---|---|")
        for c in cases:
            b, f = before.get(c.id), after.get(c.id)
            if b or f:
                print(f"| `{c.id}` | {summary(b) if b else '–'} | {summary(f) if f else '–'} |")
        return 0
    cases = [c for c in cases if (not a.only or c.id in a.only) and (not a.family or any(c.cls.startswith(f) or c.id.startswith(f) for f in a.family))]
    started, t0 = datetime.now(timezone.utc), time.perf_counter()
    results = []
    with tempfile.TemporaryDirectory(prefix="optnav-campaign-") as td:
        tmp = Path(td) / "cases"
        tmp.mkdir()
        fx = fixtures_in_child(tmp, {n for c in cases for n in c.needs} | {"dataset"})
        warm_imports()
        full = private_tmpfs(tmp, fx) if any(c.cls == "tmpfs" for c in cases) else False
        print(f"{len(cases)} cases on {tree_src}; real full disk (tmpfs): {'yes' if full else 'no, tmpfs cases skipped'}", flush=True)
        try:
            for i, c in enumerate(cases):
                if c.cls == "tmpfs" and not full:
                    results.append({"id": c.id, "cls": c.cls, "skipped": "no tmpfs here"})
                    continue
                r = run_case(c, fx, tmp, tree_src, fork=c.cls.startswith("gen-") and not a.spawn, texts=texts)
                results.append(r)
                v = verdict(c, r)
                if a.verbose or v in BAD:
                    print(f"{c.id[:60]:60s} {v}: {summary(r)[:200]}", flush=True)
                if (i + 1) % 200 == 0:
                    print(f"  … {i + 1} / {len(cases)} ({time.perf_counter() - t0:.0f} s)", flush=True)
        finally:
            if full:
                subprocess.run(["umount", str(tmp / "full")], check=False)
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1))
    tally = verdicts(cases, results)
    line = "; ".join(f"{k}: {len(v)}" for k, v in tally.items())
    print(f"{len(cases)} cases ({sum(c.expect == 'refuse' for c in cases)} bad inputs, {sum(c.expect == 'either' for c in cases)} "
          f"legal-or-refused, {sum(c.expect == 'accept' for c in cases)} controls) in {time.perf_counter() - t0:.0f} s")
    print(line)
    if a.summary_json:
        Path(a.summary_json).write_text(json.dumps(
            {"cases": len(cases), "counts": {k: len(v) for k, v in tally.items()},
             "bad": {k: tally[k] for k in BAD}, "skipped": tally["skipped"],
             "by_class": _by_class(cases, results)}, indent=1))
    if a.report:
        before = json.loads(Path(a.before).read_text()) if a.before else None
        Path(a.report).write_text(report(cases, results, before, started, time.perf_counter() - t0))
    for k in BAD:
        for cid in tally[k]:
            print(f"  {k}: {cid}")
    return 1 if a.check and any(tally[k] for k in BAD) else 0


def _by_class(cases, results) -> dict[str, dict[str, int]]:
    by_id = {r["id"]: r for r in results}
    out: dict[str, dict[str, int]] = {}
    for c in cases:
        v = verdict(c, by_id[c.id])
        out.setdefault(c.cls, {}).setdefault(v, 0)
        out[c.cls][v] += 1
    return out


def report(cases, results: list[dict], before: list[dict] | None, started: datetime, wall_s: float) -> str:
    """The results page: how it was made (command, stamp), the verdict counts (before → after
    with ``before``), the cases that are not clean, the counts by class, and every named case's outcome."""
    from optnav.sweep.stamp import scenario_stamp, stamp_lines

    after = verdicts(cases, results)
    prior = verdicts([c for c in cases if c.id in {r["id"] for r in before}], before) if before else None
    lines = ["# Bad-input campaign (tests/helpers/bad_input_campaign.py)", "",
             f"`{' '.join(['python', *sys.argv])}`", "",
             stamp_lines({"default": scenario_stamp("default")}, started, wall_s), "",
             f"{len(cases)} cases: {sum(c.expect == 'refuse' for c in cases)} bad inputs, "
             f"{sum(c.expect == 'either' for c in cases)} legal-or-refused values, {sum(c.expect == 'accept' for c in cases)} controls. "
             "The named cases (`tests/helpers/bad_input_cases.py`) run each as a subprocess; the generated families "
             "(`tests/helpers/bad_input_families.py`: every scenario key, sweep and study key, command option, file read and written) "
             "each as a child forked after `optnav.cli` is imported. A bad input counts as refused cleanly when it exits 2 "
             "with one line `optnav: error: …` naming its key, option or file, and writes nothing.", "",
             "| verdict | " + ("before | " if prior else "") + "now |", "|---|" + ("---|" if prior else "") + "---|"]
    for k, ids in after.items():
        lines.append(f"| {k} | " + (f"{len(prior[k])} | " if prior else "") + f"{len(ids)} |")
    bad = [(k, cid) for k in BAD for cid in after[k]]
    lines += ["", "Not clean now: " + (", ".join(f"`{cid}` ({k})" for k, cid in bad) if bad else "none") + ".", ""]
    lines += ["| class | cases | verdicts |", "|---|---|---|"]
    for cls, counts in _by_class(cases, results).items():
        lines.append(f"| {cls} | {sum(counts.values())} | " + ", ".join(f"{k} {n}" for k, n in sorted(counts.items())) + " |")
    by_before = {r["id"]: r for r in before} if before else {}
    lines += ["", "Every named case:", "", "| case | class | " + ("before | " if before else "") + "now |",
              "|---|---|" + ("---|" if before else "") + "---|"]
    for r in results:
        c = next(c for c in cases if c.id == r["id"])
        if c.cls.startswith("gen-"):
            continue
        was = f"{summary(by_before[r['id']])} | " if r["id"] in by_before else ("– | " if before else "")
        lines.append(f"| `{r['id']}` | {c.cls} | {was}{summary(r)} |")
    return "\n".join(lines) + "\n"


def clean(c, r: dict) -> bool:
    """Exit ``c.expect_rc`` (2), one line ``optnav: error: …`` (``optnav: …`` for a signal) naming
    one of the case's needles (``a|b``), nothing written."""
    head = "optnav: error: " if c.expect_rc == 2 else "optnav: "
    return (r["rc"] == c.expect_rc and r["stderr_lines"] == 1 and r["first"].startswith(head)
            and any(n in r["first"] for n in c.needle.split("|")) and not r["n_written"] and not r.get("n_out", 0))


def verdict(c, r: dict) -> str:
    if r.get("skipped"):
        return "skipped"
    if c.expect == "accept":  # a fine input: it must still run to exit 0, at most one warning line, no traceback
        ok = r["rc"] == 0 and not r["traceback"] and r["stderr_lines"] <= 1 and not r.get("n_damaged", 0)
        return "controls" if ok else "control changed"
    if r["rc"] == "timeout":
        return "hang"
    if r["traceback"]:
        return "traceback"
    if r.get("n_damaged", r["n_written"]):
        return "damaged files"
    if r["rc"] == 0:
        return "legal value, ran clean" if c.expect == "either" and not r["n_written"] else "silent exit 0"
    return "refused cleanly" if clean(c, r) else "not clean"


def verdicts(cases, results) -> dict[str, list[str]]:
    """Each case as: refused cleanly, a legal value that ran clean (``expect="either"``), not clean
    (a second line, the wrong exit code or no needle, or files left), a traceback, a silent exit 0,
    damaged files (an earlier file changed or removed), a hang (killed at its timeout), a control
    (a fine input that still runs to exit 0; its numbers are tested on its own) or a control
    changed, or skipped (no tmpfs here)."""
    by_id = {r["id"]: r for r in results}
    out: dict[str, list[str]] = {k: [] for k in ("refused cleanly", "legal value, ran clean", *BAD, "controls", "skipped")}
    for c in cases:
        if c.id in by_id:
            out[verdict(c, by_id[c.id])].append(c.id)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
