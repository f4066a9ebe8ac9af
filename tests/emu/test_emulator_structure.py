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
    from sim_bus.physics import World

    w = World("pick_place", seed=0, hand=False)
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
    from sim_bus.physics import World

    w = World("pick_place", seed=0, hand=True)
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
