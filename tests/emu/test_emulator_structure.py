"""The emulator core's seams: firmware talks to a narrow host Protocol, faults use public
hooks, ids are split with wamctl.puck.ids (issue 11, item 3)."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import sim_bus
from sim_bus.firmware.host import PuckHost
from sim_bus.server import SimServer

ROOT = Path(sim_bus.__file__).resolve().parent


def _private_reaches(path: Path, owners: tuple[str, ...]) -> list[str]:
    """``owner._name`` / ``self.owner._name`` attribute reads in ``path`` (owners by name)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and \
                not node.attr.startswith("__"):
            base = node.value
            name = base.id if isinstance(base, ast.Name) else (
                base.attr if isinstance(base, ast.Attribute) else
                (base.func.attr if isinstance(base, ast.Call) and
                 isinstance(base.func, ast.Attribute) else None))
            if name in owners:
                out.append(f"{path.name}:{node.lineno} {name}.{node.attr}")
    return out


def test_faults_reach_no_private_of_the_server_or_the_world():
    bad = _private_reaches(ROOT / "faults.py", ("server", "_server", "_require", "world"))
    assert bad == []
    text = (ROOT / "faults.py").read_text()
    assert "geom_friction" not in text  # the World's scale_friction does that


@pytest.mark.parametrize("name", ["base", "motor", "hand", "safety", "ft"])
def test_firmware_reaches_no_private_of_its_host(name):
    path = ROOT / "firmware" / f"{name}.py"
    assert _private_reaches(path, ("server",)) == []
    assert "sim_bus.server" not in path.read_text()  # typed against PuckHost only


def test_the_server_is_a_puck_host():
    server = SimServer("sim:structure-host", lockstep=True, hand=False)
    assert isinstance(server, PuckHost)
    for p in server.pucks.values():
        assert p.server is server


def test_server_splits_ids_with_the_shared_masks():
    text = (ROOT / "server.py").read_text()
    for literal in ("0x1F", "0x1f", "0x400", ">> 5"):
        assert literal not in text, literal


def test_world_scale_friction_scales_from_the_originals_and_restores():
    from sim_bus.physics import make_world

    w = make_world("pick_place", seed=0, hand=False)
    m = w.model
    before = m.geom_friction.copy()
    names = w.scale_friction(0.5)
    assert names and w.friction_scaled
    changed = np.nonzero(np.any(m.geom_friction != before, axis=1))[0]
    assert len(changed) > 0
    np.testing.assert_array_equal(m.geom_friction[changed], before[changed] * 0.5)
    w.scale_friction(0.25)  # from the originals, not compounded
    np.testing.assert_array_equal(m.geom_friction[changed], before[changed] * 0.25)
    w.scale_friction(1.0)
    assert not w.friction_scaled
    np.testing.assert_array_equal(m.geom_friction, before)
    # robot geoms are never touched
    for g in changed:
        assert not m.body(int(m.geom_bodyid[g])).name.startswith(("wam", "bhand"))


def test_fault_slip_goes_through_the_world_and_clear_restores():
    with SimServer("sim:structure-slip", lockstep=True, hand=False, scene="pick_place") as s:
        before = s.world.model.geom_friction.copy()
        assert s.faults.slip(0.3)
        assert s.world.friction_scaled
        s.faults.clear()
        assert not s.world.friction_scaled
        np.testing.assert_array_equal(s.world.model.geom_friction, before)


def test_one_pass_tick_only_for_the_plain_arm_group():
    """Another puck joining group 4 (the safety puck here) turns the one-pass tick off and
    the per-puck path answers, the extra member included."""
    from wamctl.bus import open_bus
    from wamctl.puck import codec
    from wamctl.puck.ids import Group

    spec = "sim:structure-group4"
    with SimServer(spec, lockstep=True, hand=False, auto_activate=False) as server:
        bus = open_bus(spec)
        try:
            server._build_routes()
            assert server._tick_group == server.arm_pucks
            bus.send(codec.make_set(10, codec_prop("GRPA"), Group.WAM))
            bus.send(codec.make_get(10, 5))  # a frame, so the routes are rebuilt
            while bus.recv(timeout=0) is not None:
                pass
            server._build_routes()
            assert server._tick_group is None
        finally:
            bus.shutdown()


def codec_prop(name: str) -> int:
    from wamctl.puck.properties import SAFETY_TABLE

    return SAFETY_TABLE[name].id


def test_one_restore_undoes_every_scaled_body_and_a_body_restore_keeps_the_others():
    """A slip that also scaled hand bodies by name is undone by one ``scale_friction(1.0)``
    to the exact originals; restoring one body leaves the others restorable (their
    originals are not forgotten, so a later scale does not take a scaled value as original)."""
    from sim_bus.physics import make_world

    w = make_world("pick_place", seed=0, hand=True)
    m = w.model
    before = m.geom_friction.copy()
    finger = next(m.body(i).name for i in range(m.nbody) if m.body(i).name.startswith("bhand"))
    w.scale_friction(0.1)             # the object
    w.scale_friction(0.1, finger)     # and a hand body, by name
    assert not np.array_equal(m.geom_friction, before)
    w.scale_friction(1.0, finger)     # this body only
    w.scale_friction(0.5)             # the object again: from its true original
    w.scale_friction(1.0)
    np.testing.assert_array_equal(m.geom_friction, before)
    assert not w.friction_scaled
    w.scale_friction(0.1, finger)
    w.scale_friction(1.0)             # every scaled geom, the hand's included
    np.testing.assert_array_equal(m.geom_friction, before)


def _runtime_imports(path: Path, modules: set[str]) -> set[str]:
    """``sim_bus`` modules ``path`` imports at run time (anywhere but ``if TYPE_CHECKING``).

    ``from pkg import sub`` counts as an import of the submodule ``pkg.sub`` when that is a
    module, else of ``pkg`` (a name its ``__init__`` defines)."""
    tree = ast.parse(path.read_text())
    typing_only = {id(n) for node in ast.walk(tree)
                   if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
                   for n in ast.walk(node)}
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("sim_bus"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in modules else node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("sim_bus"))
    return out


def _module_graph() -> dict[str, set[str]]:
    mods = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    # a module's own packages are initialised before it whatever it imports: not an edge
    return {m: {i for i in _runtime_imports(p, set(mods))
                if i in mods and i != m and not m.startswith(f"{i}.")}
            for m, p in mods.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every elementary cycle's nodes, found by a depth-first search from each node."""
    found = []

    def walk(start: str, node: str, path: list[str]) -> None:
        for nxt in sorted(graph[node]):
            if nxt == start:
                found.append(path)
            elif nxt not in path and nxt > start:  # each cycle once, from its least node
                walk(start, nxt, [*path, nxt])

    for m in sorted(graph):
        walk(m, m, [m])
    return found


def test_no_import_cycles_inside_sim_bus_lazy_imports_included():
    graph = _module_graph()
    assert "sim_bus.physics.registry" in graph["sim_bus.server"]  # the walk sees lazy imports
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


def test_the_world_knows_no_scene_by_name_and_the_registry_sits_above_both():
    graph = _module_graph()
    world = graph["sim_bus.physics.world"]
    assert "sim_bus.physics.registry" not in world
    assert {"sim_bus.physics.world", "sim_bus.physics.scenes"} <= graph["sim_bus.physics.registry"]
    for name, deps in graph.items():
        if name.startswith("sim_bus.physics.scenes"):
            assert "sim_bus.physics.world" not in deps and "sim_bus.physics.registry" not in deps


def test_the_world_takes_a_scene_object_and_uses_its_generator():
    from sim_bus.physics import World
    from sim_bus.physics.registry import make_scene, make_world
    from wamctl.errors import ConfigurationError

    scene = make_scene("bulb", seed=1)
    w = World(scene, hand=False)
    assert w.scene is scene and w.rng is scene.rng
    # the same seed by name gives the same randomised scene
    assert make_world("bulb", seed=1, hand=False).scene.release_turns == scene.release_turns
    with pytest.raises(ConfigurationError, match=r"^scene must be a Scene object, got str 'bulb'"):
        World("bulb")
