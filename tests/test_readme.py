"""The README's commands and snippets, rerun: every number they print must match the number the
README shows, to the digits shown (so the page cannot drift from what the code does).

Not compared: wall and CPU times (they depend on the machine) and the path a result is written to.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?M?|True|False|None")


def numbers(text: str) -> list[str]:
    return NUMBER.findall(text)


def same_to_the_digits_shown(shown: str, printed: str) -> bool:
    """``printed`` rounded to the precision of ``shown`` (decimals, or mantissa digits) equals it."""
    if shown in ("True", "False", "None") or printed in ("True", "False", "None"):
        return shown == printed
    scale = 1e6 if shown.endswith("M") else 1.0
    s, p = float(shown.rstrip("M")) * scale, float(printed.rstrip("M")) * (1e6 if printed.endswith("M") else 1.0)
    mantissa = shown.rstrip("M").split("e")[0]
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    if "e" in shown:
        exponent = int(shown.split("e")[1])
        return round(p / 10**exponent, decimals) == round(s / 10**exponent, decimals)
    return round(p / scale, decimals) == round(s / scale, decimals)


def cli(*args: str, cwd: Path) -> str:
    proc = subprocess.run([sys.executable, "-m", "marl_spec.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def block_after(marker: str, kind: str = "text") -> str:
    """The first ``kind`` code block after the text ``marker``."""
    start = README.index(marker)
    match = re.compile(rf"```{kind}\n(.*?)```", re.S).search(README, start)
    assert match is not None
    return match.group(1)


def test_same_to_the_digits_shown() -> None:
    assert same_to_the_digits_shown("0.332", "0.3324") and not same_to_the_digits_shown("0.332", "0.3336")
    assert same_to_the_digits_shown("2.01e+04", "2.0138e+04") and not same_to_the_digits_shown("1.34e+04", "2.01e+04")
    assert same_to_the_digits_shown("1.863M", "1.863M") and same_to_the_digits_shown("0.002", "0.00199")


@pytest.fixture(scope="module")
def quick_start_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("quick")


@pytest.fixture(scope="module")
def quick_start(quick_start_dir: Path) -> str:
    assert "pip install -e . && marl-search run intersection --spec 1\n" in README
    return cli("run", "intersection", "--spec", "1", cwd=quick_start_dir)


def test_quick_start_prints_what_the_readme_shows(quick_start: str) -> None:
    shown = block_after("The first command installs marl_spec").strip().splitlines()
    printed = quick_start.strip().splitlines()
    assert len(printed) == len(shown)
    for want, got in zip(shown, printed):
        if want.startswith("result written to"):
            continue
        if "time:" in want:  # the numbers before the times still count
            want, got = want.split("time:")[0], got.split("time:")[0]
        assert len(numbers(want)) == len(numbers(got)), (want, got)
        for a, b in zip(numbers(want), numbers(got)):
            assert same_to_the_digits_shown(a, b), (want, got)
        assert re.sub(NUMBER, "#", want) == re.sub(NUMBER, "#", got)


def test_certified_delta_and_pac_figures_match_what_is_printed(quick_start: str, quick_start_dir: Path) -> None:
    import json

    record = json.loads(
        (quick_start_dir / "results/policies/intersection/phi1/high-nash-planned/seed0.json").read_text()
    )
    delta = f"{record['certified_delta']:.3g}"
    assert same_to_the_digits_shown(re.search(r"would need K=(\S+) samples", quick_start).group(1),
                                     f"{record['a_priori_samples_per_pair']:.3g}")
    quoted = re.search(r"(\d\.\d+)·10([⁰¹²³⁴⁵⁶⁷⁸⁹]+) on Intersection φ1 with the default", README)
    assert quoted is not None
    exponent = int(quoted.group(2).translate(str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹", "0123456789")))
    assert same_to_the_digits_shown(f"{quoted.group(1)}e+{exponent:02d}", delta)
    import games
    from marl_spec import high_nash_search

    sc = games.scenario("intersection", 1)
    with pytest.raises(ValueError, match="simulator steps") as info:
        high_nash_search(sc.game, sc.specs, samples_per_pair="pac", candidates="paths")
    k, steps = re.search(r"K = (\S+) samples .*?, (\S+) simulator steps", str(info.value)).groups()
    pac = re.search(r"K ≈ (\d\.\d)·10¹⁶, i\.e\. (\d\.\d)·10¹⁸ simulator steps", README)
    assert pac is not None
    assert same_to_the_digits_shown(f"{pac.group(1)}e+16", k) and same_to_the_digits_shown(f"{pac.group(2)}e+18", steps)


def test_the_phi4_caption_gives_the_welfare_its_command_prints(tmp_path: Path) -> None:
    caption = re.search(r"\*Intersection φ4, the equilibrium HIGHNASHSEARCH found \(exact welfare ([0-9.]+)\)", README)
    assert caption is not None
    assert "marl-search run intersection --spec 4 --out intersection_phi4.json" in README
    out = cli("run", "intersection", "--spec", "4", "--out", str(tmp_path / "i4.json"), cwd=tmp_path)
    printed = re.search(r"exact evaluation on the true model: welfare ([0-9.]+)", out).group(1)
    assert same_to_the_digits_shown(caption.group(1), printed)


PYTHON_BLOCKS = re.findall(r"```python\n(.*?)```", README, re.S)


@pytest.mark.parametrize("index", range(len(PYTHON_BLOCKS)))
def test_python_snippets_print_what_their_comments_say(index: int, tmp_path: Path) -> None:
    """Each ``print(...)  # comment`` line: the numbers (and True/False/None) of the comment, up to
    its first colon, are those the call prints."""
    source = PYTHON_BLOCKS[index]
    lines = source.splitlines()
    expected: dict[int, list[str]] = {}
    for n, line in enumerate(lines):
        if line.startswith("print(") and "  # " in line:
            comment = line.split("  # ", 1)[1].split(":")[0]
            if numbers(comment):
                expected[n] = numbers(comment)
                lines[n] = line.replace("print(", f"__show({n}, ", 1)
    prelude = "import sys\n__shown = {}\ndef __show(n, *a):\n    __shown[n] = ' '.join(map(str, a))\n    print(*a)\n"
    epilogue = "\nimport json\nprint('__SHOWN__' + json.dumps(__shown))\n"
    script = tmp_path / "snippet.py"
    script.write_text(prelude + "\n".join(lines) + epilogue, encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=ROOT, capture_output=True, text=True, timeout=600, check=False
    )
    assert proc.returncode == 0, proc.stderr
    import json

    shown = json.loads(proc.stdout.rsplit("__SHOWN__", 1)[1])
    for n, want in expected.items():
        got = numbers(shown[str(n)])
        assert len(got) == len(want), (lines[n], shown[str(n)])
        assert all(same_to_the_digits_shown(a, b) for a, b in zip(want, got)), (
            PYTHON_BLOCKS[index].splitlines()[n],
            got,
        )


def test_the_check_section_prints_what_the_readme_shows(tmp_path: Path) -> None:
    marker = "## Checking a saved policy from fresh samples"
    commands = block_after(marker, "bash").strip().splitlines()
    assert commands == ["marl-search run single-lane --spec 1 --quiet --out sl1.json",
                        "marl-search check sl1.json --samples 6000 --exact"]
    cli("run", "single-lane", "--spec", "1", "--quiet", "--out", "sl1.json", cwd=tmp_path)
    printed = cli("check", "sl1.json", "--samples", "6000", "--exact", cwd=tmp_path).strip().splitlines()
    shown = block_after(marker).strip().splitlines()
    assert len(printed) == len(shown)
    for want, got in zip(shown, printed):
        assert re.sub(NUMBER, "#", want) == re.sub(NUMBER, "#", got), (want, got)
        assert all(same_to_the_digits_shown(a, b) for a, b in zip(numbers(want), numbers(got))), (want, got)
    # the prose after the block: the default K's ε̄ (exit 1: not certified) and the search's own ε̄ and samples
    prose = re.search(
        r"--samples 2000` the same check gives ε̄ = ([0-9.]+) and exits 1.*?"
        r"reached ε̄ = ([0-9.]+)\s+with ([0-9.]+M) samples",
        README,
        re.S,
    )
    assert prose is not None
    proc = subprocess.run(
        [sys.executable, "-m", "marl_spec.cli", "check", "sl1.json"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 1, proc.stderr
    assert same_to_the_digits_shown(prose.group(1), re.search(r"ε̄ = ([0-9.]+)", proc.stdout).group(1))
    import json

    record = json.loads((tmp_path / "sl1.json").read_text())
    assert same_to_the_digits_shown(prose.group(2), str(record["epsilon_bound"]))
    assert same_to_the_digits_shown(prose.group(3), f"{record['samples'] / 1e6:.3f}M")  # a run record: the total


def test_the_layout_names_every_room_and_top_level_module() -> None:
    """The Layout section lists every package (a room's subpackages too) and every top-level module of marl_spec."""
    block = README.split("## Layout", 1)[1].split("```text", 1)[1].split("```", 1)[0]
    package = ROOT / "marl_spec"
    rooms = sorted(p.name for p in package.iterdir() if (p / "__init__.py").exists())
    rooms += sorted(p.parent.name for p in package.glob("*/*/__init__.py"))
    modules = sorted(p.name for p in package.glob("*.py") if p.name != "__init__.py")
    missing = [f"{room}/" for room in rooms if not re.search(rf"(?m)^\s+{room}/", block)]
    missing += [m for m in modules if not re.search(rf"(?<![\w/]){re.escape(m)}", block)]
    assert not missing, f"the README's Layout section does not name: {', '.join(missing)}"
