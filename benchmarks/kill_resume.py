"""Kill a tiny training run with SIGKILL at random moments; check that every rerun resumes exactly.

    python benchmarks/kill_resume.py [--kills 20] [--epochs 30] [--output DIR] [--seed 0]

Each attempt reruns the same run (a "basic" PWOC-3D on 64x64 synthetic scenes,
one eager step per epoch, so that an epoch is mostly its backup) into the same
folder and kills it at a random moment of its training, from the start of its
first epoch to about two epochs later (an epoch's length is learnt from the
attempts), so that kills land in steps, validation and every write of the
backup. After each attempt it checks:

- the rerun started at the epoch after the newest committed backup (no
  epoch lost, none repeated);
- the backup's log holds epochs 0 .. N-1 once each; training_log.csv holds
  the same rows, or all but the last (a kill between the two writes);
- best.json names an epoch of the backup's log;
- temporaries left by the previous attempt's kill are gone.

Then it runs to the end and checks that the log, the best weights and the
backup agree. Prints a summary; exits 1 if any check failed. Not a test: it
takes about ten minutes on two cores.
"""

import argparse
import csv
import hashlib
import json
import os
import queue
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time

ENV = {**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3"}


def _child(output, epochs):
    import keras

    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.trainer import train

    class Progress(keras.callbacks.Callback):
        def on_epoch_begin(self, epoch, logs=None):
            print("begin", epoch, flush=True)

        def on_epoch_end(self, epoch, logs=None):
            print("end", epoch, flush=True)

    tiny = get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(4, 1), batch_size=1, steps_per_epoch=1)
    train(recipe=tiny, output_dir=output, variant="basic", epochs=epochs, verbose=0, run_eagerly=True,
          callbacks=[Progress()])
    print("done", flush=True)


def _state(output):
    """(newest committed epoch, its record) of the run's backup, (0, None) without one."""
    from pwoc3d_keras.training.backup import committed_generations

    for generation in committed_generations(os.path.join(output, "backup")):
        if not isinstance(generation, Exception):
            return generation.epoch, generation
    return 0, None


def _csv_rows(output):
    path = os.path.join(output, "training_log.csv")
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [{key: float(value) for key, value in row.items()} for row in csv.DictReader(f)]


def _temporaries(output):
    from pwoc3d_keras.io.atomic import TEMPORARY_PREFIX

    return sorted(os.path.join(root, name) for root, folders, files in os.walk(output)
                  for name in folders + files if name.startswith(TEMPORARY_PREFIX))


def _check(output, problems, label):
    """Check the run folder after an attempt; append what is wrong to `problems`; return (epoch, log lag)."""
    epoch, generation = _state(output)
    rows = _csv_rows(output)
    record_log = generation.record["log"] if generation is not None else []
    if [int(row["epoch"]) for row in record_log] != list(range(epoch)):
        problems.append(f"{label}: the backup's log holds epochs {[row['epoch'] for row in record_log]}, "
                        f"not 0..{epoch - 1}")
    if rows not in (record_log, record_log[:-1]):
        problems.append(f"{label}: training_log.csv ({len(rows)} rows) is neither the backup's log nor one behind")
    best_path = os.path.join(output, "best.json")
    if os.path.exists(best_path):
        with open(best_path) as f:
            best = json.load(f)
        if not 1 <= best["epoch"] <= epoch:
            problems.append(f"{label}: best.json names epoch {best['epoch']}, which the backup (at {epoch}) lacks")
    return epoch, len(record_log) - len(rows)


def _sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def _final_check(output, epochs, problems):
    epoch, generation = _state(output)
    rows = _csv_rows(output)
    if epoch != epochs or [int(row["epoch"]) for row in rows] != list(range(epochs)):
        problems.append(f"final: backup at epoch {epoch}, log epochs {[int(r['epoch']) for r in rows]}")
        return
    if rows != generation.record["log"]:
        problems.append("final: training_log.csv differs from the backup's log")
    with open(os.path.join(output, "best.json")) as f:
        best = json.load(f)
    monitor = [row[best["monitor"]] for row in rows]
    if best["epoch"] != monitor.index(min(monitor)) + 1 or best != generation.record["best"]:
        problems.append(f"final: best.json {best} is not the log's minimum")
    best_file = generation.files["best"]
    if _sha256(os.path.join(output, "best.weights.h5")) != generation.record["sha256"][best_file]:
        problems.append("final: best.weights.h5 differs from the backup's best weights")
    if _temporaries(output):
        problems.append(f"final: temporaries left: {_temporaries(output)}")


def _attempt(output, epochs, delay):
    """Start a run; SIGKILL it `delay` seconds after its first epoch begins (None: let it finish).

    Returns (exit status, the epochs it began, the epochs it ended, the seconds between its epochs' begins).
    """
    child = subprocess.Popen([sys.executable, __file__, "--child", output, str(epochs)], env=ENV,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put((time.monotonic(), line)) for line in child.stdout],
                     daemon=True).start()
    stderr = []
    threading.Thread(target=lambda: stderr.extend(child.stderr), daemon=True).start()
    began, ended, times = [], [], []
    while True:
        try:
            at, line = lines.get(timeout=0.01)
        except queue.Empty:
            if times and delay is not None and time.monotonic() - times[0] >= delay:
                child.send_signal(signal.SIGKILL)
                break
            if child.poll() is not None and lines.empty():
                break
            continue
        kind, _, value = line.strip().partition(" ")
        if kind == "begin":
            began.append(int(value))
            times.append(at)
        elif kind == "end":
            ended.append(int(value))
    child.wait()
    if child.returncode not in (0, -signal.SIGKILL):
        print("".join(stderr)[-3000:], file=sys.stderr)
    return child.returncode, began, ended, [b - a for a, b in zip(times, times[1:])]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--output", help="run folder (default: a fresh temporary folder)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--child", nargs=2, metavar=("OUTPUT", "EPOCHS"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(args.child[0], int(args.child[1]))
        return 0

    output = args.output or tempfile.mkdtemp(prefix="kill-resume-")
    rng = random.Random(args.seed)
    problems, rows = [], []
    # Seconds an epoch takes: from epochs that ended, else grown until kills let one end.
    gaps, scale = [], 3.0
    start = time.monotonic()
    for kill in range(args.kills):
        committed, _ = _state(output)
        if committed >= args.epochs:
            break
        before_temporaries = _temporaries(output)
        delay = rng.uniform(0, 2 * scale)
        status, began, ended, seconds = _attempt(output, args.epochs, delay)
        gaps.extend(seconds)
        scale = sorted(gaps)[len(gaps) // 2] if gaps else scale * (1.5 if not ended else 1.0)
        label = f"kill {kill + 1}"
        if began and began[0] != committed:
            problems.append(f"{label}: resumed at epoch {began[0]}, the backup had {committed} finished")
        if len(began) > 1 and began != list(range(began[0], began[0] + len(began))):
            problems.append(f"{label}: epochs began out of order: {began}")
        stale = sorted(set(before_temporaries) & set(_temporaries(output)))
        if began and stale:
            problems.append(f"{label}: temporaries of the previous kill survived: {stale}")
        epoch, lag = _check(output, problems, label)
        left = _temporaries(output)
        rows.append((kill + 1, delay, status, began[:1], committed, epoch, lag, len(left)))
    committed, _ = _state(output)
    status, began, ended, _ = _attempt(output, args.epochs, None)
    if status != 0:
        problems.append(f"final run exited {status}")
    if began and began[0] != committed:
        problems.append(f"final run resumed at {began[0]}, the backup had {committed}")
    _final_check(output, args.epochs, problems)

    print(f"{'kill':>4} {'delay s':>7} {'status':>6} {'resumed at':>10} {'backup before':>13} "
          f"{'backup after':>12} {'log lag':>7} {'temporaries left':>16}")
    for kill, delay, status_, first, before, after, lag, left in rows:
        resumed = str(first[0]) if first else "-"
        print(f"{kill:>4} {delay:>7.2f} {status_:>6} {resumed:>10} {before:>13} {after:>12} {lag:>7} {left:>16}")
    killed = sum(1 for row in rows if row[2] == -signal.SIGKILL)
    mid_write = sum(1 for row in rows if row[7] > 0)
    print(f"\n{killed} SIGKILLs ({mid_write} in the middle of a write, {sum(r[6] for r in rows)} between the "
          f"backup and the log), then a run to the end: final run began at epoch "
          f"{began[0] if began else '-'} and exited {status}; {args.epochs} epochs in {output} "
          f"after {time.monotonic() - start:.0f} s")
    if problems:
        print(f"{len(problems)} problems:\n  " + "\n  ".join(problems))
        return 1
    print("no epoch lost or repeated; the CSV log, the best weights and the backup agree")
    return 0


if __name__ == "__main__":
    sys.exit(main())
