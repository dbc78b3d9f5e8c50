"""The firmware's input path under libFuzzer on the host (firmware/fuzz): the committed seed
corpus is what its generator writes, replays without a sanitizer report or a broken
invariant, and a short run of fresh inputs from a fixed seed finds nothing either."""
from __future__ import annotations

import fcntl
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FUZZ_DIR = ROOT / "firmware" / "fuzz"
CORPUS = FUZZ_DIR / "corpus"
BUILD = ROOT / "build" / "fuzz"
FUZZER = BUILD / "fuzz_input"
FRESH_RUNS = 20_000
SEED = 1
MAX_FILES = 100
MAX_BYTES = 200 * 1024
# What a failed run prints first: our invariants, UBSan, ASan, libFuzzer's own (timeout, leak...).
FAILURE = re.compile(r"fuzz invariant broken: .*|[^\n]*runtime error: .*|ERROR: AddressSanitizer: .*|"
                     r"ERROR: LeakSanitizer: .*|ERROR: libFuzzer: .*|ALARM: .*")


def _failure(output: str) -> str:
    """The first failure line of a libFuzzer run and the input it saved, for an assert message."""
    found = FAILURE.search(output)
    saved = re.search(r"Test unit written to (\S+)", output)
    what = found.group(0) if found else "no failure line; last output:\n" + output[-2000:]
    return what + (f"\ninput saved as {saved.group(1)}" if saved else "")


@pytest.fixture(scope="module")
def fuzzer() -> Path:
    """The fuzz target, built with make (serialised: xdist workers share the build directory)."""
    if shutil.which("clang-14") is None and shutil.which("clang") is None:
        pytest.skip("clang is not installed: apt-get install clang-14 libclang-rt-14-dev (scripts/setup does)")
    BUILD.mkdir(parents=True, exist_ok=True)
    with open(BUILD / ".build-lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        result = subprocess.run(["make", "-C", str(FUZZ_DIR)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"make -C firmware/fuzz failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return FUZZER


def _run(args: list[str], timeout_s: float) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, timeout=timeout_s, cwd=BUILD)


def test_corpus_is_small_and_generated(tmp_path: Path):
    files = sorted(CORPUS.glob("*.bin"))
    total = sum(f.stat().st_size for f in files)
    assert 0 < len(files) < MAX_FILES, f"{len(files)} corpus files in {CORPUS}, expected 1..{MAX_FILES - 1}"
    assert total < MAX_BYTES, f"corpus holds {total} bytes, more than {MAX_BYTES}"
    result = subprocess.run([sys.executable, str(FUZZ_DIR / "gen_corpus.py"), str(tmp_path)], capture_output=True,
                            text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}, timeout=120)
    assert result.returncode == 0, f"gen_corpus.py failed:\n{result.stderr[-3000:]}"
    generated = {f.name: f.read_bytes() for f in tmp_path.glob("*.bin")}
    committed = {f.name: f.read_bytes() for f in files}
    differ = sorted(n for n in generated.keys() | committed.keys() if generated.get(n) != committed.get(n))
    assert not differ, (
        f"committed corpus differs from gen_corpus.py's output in {differ}: run make -C firmware/fuzz corpus"
    )


def test_corpus_replays_clean(fuzzer: Path):
    files = sorted(str(f) for f in CORPUS.glob("*.bin"))
    result = _run([str(fuzzer), "-timeout=10", *files], timeout_s=60)
    output = result.stdout + result.stderr
    assert result.returncode == 0, f"replaying the corpus failed: {_failure(output)}"
    executed = output.count("\nExecuted ")
    assert executed == len(files), f"libFuzzer executed {executed} of the {len(files)} corpus files"


def test_fresh_inputs_break_nothing(fuzzer: Path, tmp_path: Path):
    artifacts = tmp_path / "artifacts"
    artifacts.mkdir()
    args = [str(fuzzer), str(tmp_path), str(CORPUS), f"-runs={FRESH_RUNS}", f"-seed={SEED}", "-timeout=10",
            "-max_total_time=45", f"-artifact_prefix={artifacts}/"]
    result = _run(args, timeout_s=90)
    output = result.stdout + result.stderr
    assert result.returncode == 0, f"fuzzing {FRESH_RUNS} inputs (seed {SEED}) failed: {_failure(output)}"
    done = re.search(r"Done (\d+) runs", output)
    assert done is not None and int(done.group(1)) >= FRESH_RUNS, \
        f"libFuzzer stopped before {FRESH_RUNS} runs: {done.group(0) if done else output[-1000:]}"
