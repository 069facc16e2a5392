"""The README and the documentation site say what the code does.

- The Python examples of the README and of the getting-started page run and print what the page
  says they print.
- Every option of ``wbc list``, ``wbc run`` and ``wbc bench`` is in the CLI reference, with its
  default; every key of a real ``wbc run --json`` and ``wbc bench --json`` output is in the JSON
  page.
- The README stays short, and nothing in it or in the docs refers to files outside the
  repository or to the project's development history.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from wbc.app.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
CLI_PAGE = DOCS / "cli.md"
JSON_PAGE = DOCS / "json.md"

#: A Python block followed by the text it prints.
EXAMPLE = re.compile(r"```python\n(.*?)```\n\nIt prints:\n\n```text\n(.*?)```", re.S)
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def examples(page: Path) -> list[tuple[str, str]]:
    """(code, expected output) of every 'It prints:' example on a page."""
    return [(m.group(1), m.group(2)) for m in EXAMPLE.finditer(page.read_text(encoding="utf-8"))]


def same_output(got: str, expected: str, rel: float = 0.05) -> bool:
    """Equal text, numbers within ``rel`` (the pages print two or three significant digits)."""
    got_words, expected_words = got.split(), expected.split()
    if len(got_words) != len(expected_words):
        return False
    for g, e in zip(got_words, expected_words, strict=True):
        gn, en = NUMBER.fullmatch(g.rstrip(",")), NUMBER.fullmatch(e.rstrip(","))
        if en is not None and gn is not None:
            if not math.isclose(float(gn.group()), float(en.group()), rel_tol=rel):
                return False
        elif g != e:
            return False
    return True


EXAMPLES = [
    pytest.param(code, out, id=f"{page.name}-{k}")
    for page in (README, DOCS / "getting-started.md")
    for k, (code, out) in enumerate(examples(page))
]


def test_the_readme_has_its_example():
    assert len(examples(README)) == 1
    assert len(EXAMPLES) >= 3


@pytest.mark.parametrize(("code", "expected"), EXAMPLES)
def test_example_prints_what_the_page_says(code, expected, tmp_path):
    script = tmp_path / "example.py"
    script.write_text(code, encoding="utf-8")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, str(script)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert same_output(done.stdout, expected), (
        f"printed {done.stdout!r}, the page says {expected!r}"
    )


def test_same_output_compares_numbers_and_words():
    assert same_output("agree 1.93e-09 m\n", "agree 1.9e-09 m")
    assert not same_output("agree 2.5e-09 m", "agree 1.9e-09 m")
    assert not same_output("explained 1.9e-09 m", "agree 1.9e-09 m")
    assert not same_output("agree 1.9e-09", "agree 1.9e-09 m")


# --- the CLI reference -------------------------------------------------------------------------


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("wbc has no subcommands")


def section(text: str, heading: str) -> str:
    """The Markdown between ``heading`` and the next heading of the same or a higher level."""
    level = heading.split(" ", 1)[0]
    start = text.index(heading + "\n")
    rest = text[start + len(heading) + 1 :]
    ends = [m.start() for m in re.finditer(rf"^#{{1,{len(level)}}} ", rest, re.M)]
    return rest[: ends[0]] if ends else rest


def table_rows(markdown: str) -> dict[str, list[str]]:
    """First-column code name → the row's cells, for every table row of a Markdown text."""
    rows = {}
    for line in markdown.splitlines():
        m = re.match(r"^\| `([^`]+)` \|(.*)\|\s*$", line)
        if m:
            rows[m.group(1)] = [cell.strip() for cell in m.group(2).split("|")]
    return rows


def documented_default(action: argparse.Action, cells: list[str]) -> bool:
    """Whether a row's default cell states the option's default."""
    default, cell = action.default, cells[0]
    if default is None or default is False or isinstance(action, argparse._StoreTrueAction):
        return bool(cell)  # "none", "off", "all", or the value chosen when it is left out
    if isinstance(default, bool | int | float):
        numbers = [float(x) for x in NUMBER.findall(cell)]
        return any(math.isclose(x, float(default)) for x in numbers)
    return f"`{default}`" in cell


CLI_TEXT = CLI_PAGE.read_text(encoding="utf-8")
OPTIONS = [
    pytest.param(
        name,
        action,
        id=f"{name}-{action.option_strings[-1] if action.option_strings else action.dest}",
    )
    for name, sub in subcommands(build_parser()).items()
    for action in sub._actions
    if not isinstance(action, argparse._HelpAction)
]


@pytest.mark.parametrize(("command", "action"), OPTIONS)
def test_every_option_is_in_the_cli_reference_with_its_default(command, action):
    rows = table_rows(section(CLI_TEXT, f"## `wbc {command}`"))
    key = action.option_strings[-1] if action.option_strings else action.dest
    assert key in rows, f"`wbc {command} {key}` is not in {CLI_PAGE.name}"
    assert documented_default(action, rows[key]), (
        f"{CLI_PAGE.name} gives {rows[key][0]!r} as the default of `wbc {command} {key}`, "
        f"the parser has {action.default!r}"
    )


def test_the_global_options_are_in_the_cli_reference():
    rows = table_rows(section(CLI_TEXT, "## Global options"))
    for action in build_parser()._actions:
        if action.option_strings and not isinstance(action, argparse._HelpAction):
            assert action.option_strings[-1] in rows


def test_table_rows_reads_code_names():
    rows = table_rows("| `--dt` | 1e-3 | s | control period |\n| plain | x |\n")
    assert rows == {"--dt": ["1e-3", "s", "control period"]}


# --- the JSON page -----------------------------------------------------------------------------

#: Objects whose keys are names (tasks, limbs, cases, ...) rather than fixed keys.
NAMED = {
    "tasks": "<task>",
    "torque.peak_abs_by_limb_Nm": "<limb>",
    "agreement.verdicts": "<verdict>",
    "statuses": "<solver>",
    "statuses.<solver>": "<status>",
    "sources": "<solver>",
    "parameters.gains": "<task>",
    "series": "<name>",
    "cases": "<case>",
    "cases.<case>.stages_us": "<stage>",
    "cases.<case>.ticks_per_second": "<config>",
    "cases.<case>.restarts": "<config>",
    "versions": "<package>",
    "vs.versions": "<package>",
}


def key_paths(obj: dict, prefix: str = "") -> tuple[set[str], set[str]]:
    """Dotted key paths of a JSON object (named keys replaced by their placeholder), and the
    names met under those placeholders."""
    paths: set[str] = set()
    names: set[str] = set()
    for key, value in obj.items():
        if prefix in NAMED:
            names.add(key)
            key = NAMED[prefix]
        path = f"{prefix}.{key}" if prefix else key
        paths.add(path)
        if isinstance(value, dict):
            sub_paths, sub_names = key_paths(value, path)
            paths |= sub_paths
            names |= sub_names
    return paths, names


def assert_documented(output: dict) -> None:
    text = JSON_PAGE.read_text(encoding="utf-8")
    documented = set(table_rows(text))
    paths, names = key_paths(output)
    missing = sorted(paths - documented)
    assert not missing, f"keys missing from {JSON_PAGE.name}: {missing}"
    unnamed = sorted(n for n in names if f"`{n}`" not in text)
    assert not unnamed, f"names missing from {JSON_PAGE.name}: {unnamed}"


def test_key_paths_replace_names_by_placeholders():
    paths, names = key_paths({"tasks": {"com": {"max_position_error_m": 0.1}}, "dt": 1e-3})
    assert paths == {"tasks", "tasks.<task>", "tasks.<task>.max_position_error_m", "dt"}
    assert names == {"com"}


def run_json(tmp_path: Path, *args: str) -> dict:
    out = tmp_path / "out.json"
    assert main([*args, "--quiet", "--json", str(out)]) == 0
    return json.loads(out.read_text(encoding="utf-8"))


def test_every_key_of_wbc_run_json_is_documented(tmp_path):
    summary = run_json(tmp_path, "run", "scissors", "--duration", "0.01", "--no-files")
    assert {"contact", "disturbances", "agreement", "torque"} <= set(summary)
    assert_documented(summary)


def test_every_key_of_a_wheel_turn_run_is_documented(tmp_path):
    summary = run_json(tmp_path, "run", "wheel-turn", "--duration", "0.01", "--no-files")
    assert "wheel_inertia_kgm2" in summary["parameters"] and "series" in summary
    assert_documented(summary)


def test_every_key_of_a_box_carry_run_is_documented(tmp_path):
    summary = run_json(tmp_path, "run", "box-carry", "--duration", "0.01", "--no-files")
    assert "internal force (N)" in summary["series"]
    assert_documented(summary)


def test_every_key_of_a_box_carry_run_in_mujoco_is_documented(tmp_path):
    pytest.importorskip("mujoco")
    args = ["run", "box-carry", "--sim", "mujoco", "--duration", "0.01", "--no-files"]
    summary = run_json(tmp_path, *args)
    assert "simulated internal force (N)" in summary["series"]
    assert_documented(summary)


def test_every_key_of_a_mujoco_run_with_a_push_is_documented(tmp_path):
    pytest.importorskip("mujoco")
    summary = run_json(
        tmp_path, "run", "scissors", "--sim", "mujoco", "--push", "10@0.005",
        "--duration", "0.01", "--no-files",
    )  # fmt: skip
    assert summary["disturbances"]["push"] is not None and "mujoco" in summary
    assert_documented(summary)


def test_every_key_of_wbc_bench_json_is_documented(tmp_path):
    results = run_json(
        tmp_path, "bench", "--cases", "hubo2plus-scissors", "talos-hands-cross", "--ticks", "5"
    )
    assert "collision" in results["cases"]["talos-hands-cross"]
    assert_documented(results)


def test_an_undocumented_key_is_caught():
    with pytest.raises(AssertionError, match="no_such_key"):
        assert_documented({"scenario": "scissors", "no_such_key": 1})


# --- self-contained pages ----------------------------------------------------------------------

PAGES = [README, *sorted(DOCS.rglob("*.md"))]
FORBIDDEN = re.compile(
    r"\.\./shared|shared/robots|design §|design eq|\bissue \d+|\bsessions?\b|anchors\.md"
    r"|what changed|changelog entry",
    re.I,
)


def test_the_readme_is_short():
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 300


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_pages_are_self_contained(page):
    text = page.read_text(encoding="utf-8")
    hits = [m.group() for m in FORBIDDEN.finditer(text)]
    assert not hits, f"{page.name} refers to {hits}"


def test_local_links_and_images_of_the_readme_exist():
    text = README.read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [t for t in targets if "://" not in t]
    assert local
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"


# --- the Hubo II+ tables of the robots page ----------------------------------------------------

ROBOTS_TEXT = (DOCS / "robots.md").read_text(encoding="utf-8")


def bracketed(cell: str) -> list[float]:
    return [float(x) for x in cell.strip("[] ").split()]


@pytest.fixture(scope="module")
def hubo_model():
    import robots

    return robots.load("hubo2plus", geometry=False).model


def close(a, b) -> bool:
    return all(math.isclose(x, y, rel_tol=1e-6, abs_tol=1e-12) for x, y in zip(a, b, strict=True))


def test_the_joint_table_is_the_model(hubo_model):
    rows = re.findall(r"^\| `([LR]?[A-Z]{2,3})`(?: ¹)? \| (\w+) \| \+([xyz]) \| (\[[^]]*\]) \| "
                      r"(\S+) … (\S+) \| (\S+) \| (\S+) \|$", ROBOTS_TEXT, re.M)  # fmt: skip
    assert len(rows) == 25
    m = hubo_model
    for code, parent, _axis, translation, lo, hi, torque, velocity in rows:
        j = m.getJointId(code)
        iq, iv = m.idx_qs[j], m.idx_vs[j]
        assert (m.names[m.parents[j]] if m.parents[j] > 1 else "torso") == parent
        assert close(bracketed(translation), m.jointPlacements[j].translation), code
        assert close([float(lo), float(hi)], [m.lowerPositionLimit[iq], m.upperPositionLimit[iq]])
        assert close([float(torque), float(velocity)], [m.effortLimit[iv], m.velocityLimit[iv]])


def test_the_body_table_is_the_model(hubo_model):
    pattern = r"^\| Body_\w+ \| (\(base\)|`\w+`) \| (\S+) \| (\[[^]]*\]) \| (\[[^]]*\]) \|$"
    rows = re.findall(pattern, ROBOTS_TEXT, re.M)
    assert len(rows) == 26
    m = hubo_model
    for moved_by, mass, com, inertia in rows:
        j = 1 if moved_by == "(base)" else m.getJointId(moved_by.strip("`"))
        body = m.inertias[j]
        I = body.inertia
        assert close([float(mass)], [body.mass]), moved_by
        assert close(bracketed(com), body.lever), moved_by
        terms = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
        assert close(bracketed(inertia), terms), moved_by
