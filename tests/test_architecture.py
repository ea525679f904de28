"""The package layout: imports go one way, no two modules import each other, and a fixed
checkpoint on fixed seeds behaves as when its results were committed."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Lower layers never import higher ones; packages on one layer do not import each other.
LAYERS = {"robot_model": 0, "sim": 1, "controllers": 1, "bilateral": 2, "learning": 3, "tools": 4}


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Every project module -> the project modules it imports, at any depth of the file
    (function-level imports included)."""
    modules = {_module(p): p for package in LAYERS for p in (ROOT / package).rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            deps |= {t for t in targets if t in modules and t != name}
        graph[name] = deps
    return graph


def test_no_upward_or_sideways_import():
    bad = []
    for module, deps in import_graph().items():
        package = module.split(".")[0]
        for dep in deps:
            other = dep.split(".")[0]
            if other != package and LAYERS[other] >= LAYERS[package]:
                bad.append(f"{module} -> {dep}")
    assert bad == [], bad


def test_no_import_cycle():
    graph = import_graph()
    # Package __init__ modules re-export their children; an edge child -> parent package is
    # the child importing a sibling through it, which is not a cycle in the code.
    state: dict[str, int] = {}
    cycles = []

    def visit(node, stack):
        state[node] = 1
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep) :] + [dep])
            elif dep not in state:
                visit(dep, stack + [dep])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert cycles == [], cycles


def test_the_graph_sees_function_level_imports():
    graph = import_graph()
    assert "learning.checkpoint" in graph["learning.runner"]  # imported inside a method
    assert "bilateral.session" in graph["bilateral.link_cli"]


# Rollouts of the fixture LSTM (tests/fixtures.py), made under the releases pinned in
# constraints.txt (MuJoCo 4.1.0) on the CPU it names (an AMD EPYC): two lifted with command-guard
# interventions, one failed (extrapolation, 4.5). Results made before 2026-12-16 (MuJoCo 4.0.1)
# differ under 4.1.0 in their guard-event counts. On that CPU the rollout is reproduced exactly.
# Another CPU takes other float32 kernels in torch (another vector width), and the closed loop
# amplifies the last-bit differences: on an Intel Xeon (2026-12-17) the outcomes were the same,
# the guard-event counts 3 / 5 / 1 against 4 / 5 / 1 and the peak torque ratio 1-8 % apart. There
# the test asserts the outcome and the closed loop's size only; that still fails when the
# command is interpolated or the image low-pass filtered (both measured there: the 4.5 rollout
# loses its guard event).
@pytest.mark.parametrize("rollout", ["p+1.0_t1", "p+0.5_t1", "p+4.5_t4"])
def test_a_committed_checkpoint_reproduces_its_committed_rollouts(rollout):
    from learning.autonomous import run_policy
    from learning.runner import policy_from_checkpoint
    from tests.fixtures import LSTM_CHECKPOINT, LSTM_MADE_ON
    from tests.fixtures import rollout as committed_rollout
    from tools.research.experiment.provenance import cpu_model

    committed = committed_rollout("lstm-ss-wo-s1", rollout)
    policy, state = policy_from_checkpoint(LSTM_CHECKPOINT)
    result = run_policy(policy, state, committed["position"], committed["seed"])
    assert result.lifted == committed["lifted"]
    assert result.placed == committed["placed"]
    if cpu_model() == LSTM_MADE_ON:
        assert result.report["guard_events"] == committed["guard_events"]
        assert result.report["max_torque_over_clip"] == pytest.approx(
            committed["max_torque_over_clip"], rel=1e-9
        )
    else:
        events, expected = result.report["guard_events"], committed["guard_events"]
        assert set(events) == set(expected), (events, expected)
        for kind, count in expected.items():
            assert abs(events[kind] - count) <= 2, (kind, events[kind], count)
        assert result.report["max_torque_over_clip"] == pytest.approx(
            committed["max_torque_over_clip"], rel=0.2
        )


#: Modules that drive the follower from something other than a leader: each goes through
#: bilateral.drive.drive_follower, none advances the plant itself.
DRIVEN_BY_THE_ONE_LOOP = [
    "learning/autonomous.py",
    "learning/autonomous_hardware.py",
    "learning/wipe_rollout.py",
    "bilateral/replay.py",
]


@pytest.mark.parametrize("path", DRIVEN_BY_THE_ONE_LOOP)
def test_every_follower_rollout_goes_through_the_one_loop(path):
    tree = ast.parse((ROOT / path).read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    names = {
        c.func.attr if isinstance(c.func, ast.Attribute) else getattr(c.func, "id", "")
        for c in calls
    }
    assert "drive_follower" in names
    # no plant advanced here: neither the scene's step nor an ArmPair's write
    assert not names & {"step", "write", "control"}, sorted(names & {"step", "write", "control"})


def test_both_backends_declare_everything_an_arm_pair_has():
    from bilateral.arms import ArmPair, SimArms
    from bilateral.dynamixel.backend import DynamixelArms

    members = {m for m in dir(ArmPair) if not m.startswith("_")} | {"simulated"}
    for backend in (SimArms, DynamixelArms):
        missing = sorted(m for m in members if not hasattr(backend, m))
        assert not missing, f"{backend.__name__} lacks {missing}"


def test_the_tests_of_the_research_apparatus_are_marked_so_make_test_leaves_them_to_ci():
    """A test module importing tools.research or tools.bench at its top carries the marker
    ``research`` (make test-research; .ci/run runs both)."""
    unmarked = []
    for path in sorted((ROOT / "tests").glob("test_*.py")):
        text = path.read_text()
        tree = ast.parse(text)
        research = any(
            isinstance(n, ast.ImportFrom)
            and (n.module or "").startswith(("tools.research", "tools.bench"))
            for n in tree.body
        )
        if research and "pytestmark = pytest.mark.research" not in text:
            unmarked.append(path.name)
    assert not unmarked
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make test\n" in ci and "make test-research" in ci
