"""Scene "bulb": a light bulb in a screw socket that comes loose after some turns
(paper experiment 2), plus the bin it is carried to."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from sim_bus.physics import params as P
from sim_bus.physics.scenes._base import Scene, add_bin, add_table
from wamctl.errors import ConfigurationError

__all__ = ["BulbScene"]

#: The grasp latch (option ``grasp_latch``): the palm body the bulb is welded to, the inner
#: finger angle all three fingers must pass [rad], the glass centre's region in the palm frame
#: (distance from the palm axis [m], depth below the palm base [m]), and the mean inner angle
#: by which the opening hand lets go, below its most closed since the latch [rad] (at once:
#: waiting for a wide-open hand, the arm already moving home flung the bulb past the bin).
GRASP_BODY = "bhand_palm"
LATCH_CLOSE = 1.2
LATCH_RADIUS = 0.03
LATCH_DEPTH = (0.12, 0.20)
LATCH_OPEN = 0.15


class BulbScene(Scene):
    """Bulb screwed into a socket on a post; helical coupling until a release turn count.

    Mechanism (scripted joint coupling, not thread contact): a light *carrier* body
    has a slide joint ``bulb_rise`` and a hinge ``bulb_turn`` about the socket axis (world
    z), tied by a joint equality ``rise = pitch * turn / 2π`` (the thread) and with Coulomb
    friction ``thread_friction`` on the hinge. The carrier weighs 1 kg with gravity
    compensation (inertia without weight) so that MuJoCo's soft thread constraint is stiff
    and the thread's solimp is near 1, so that MuJoCo's soft thread constraint is stiff
    (armature would not do: the constraint softness uses the bodies' mass, not armature).
    The bulb itself is a free body *welded* to the carrier while engaged, so the hand grips
    and turns a real free body (with ``grasp_latch``: through the latch weld). Unscrewing is
    positive ``turn`` (counter-clockwise seen from above). When ``turn`` reaches
    ``release_turns`` turns, the weld and the thread are switched off: the bulb is free, and
    the socket's contact spring pushes it up with ``spring_force`` decaying linearly to zero
    over ``spring_stroke`` of rise, so an upward force on the hand then accelerates it.

    Options
    -------
    socket_pos : (x, y, z) [m]
        Top of the socket (the bulb's seat), axis vertical.
    pitch : float [m]
        Thread pitch (E27: 3.629 mm).
    release_turns : float or None
        Turns until the bulb comes loose; None = seeded uniform in ``release_range``.
    release_range : (float, float)
    thread_friction : float [N·m]
    spring_force : float [N]
    spring_stroke : float [m]
    bin : bool
        Add the bin (drop target) at ``bin_pos``.
    bin_pos : (x, y) [m]
    glass_mass : float [kg]
        Mass of the glass (the rest of the bulb is 20 g). MuJoCo's contact stiffness scales
        with the bodies' effective mass: with the real 20 g the BarrettHand's fingers close
        *through* the glass (measured: no stall, the fingertips end inside the sphere); the
        light-bulb experiment uses 0.25 kg.
    glass_shape : {"sphere", "capsule"}
    grasp_latch : bool
        Model the hand's cage as a latch: once all three fingers have closed past
        ``LATCH_CLOSE`` with the glass in the palm's grasp region, the bulb is welded to the
        palm; as soon as the hand opens (mean inner angle ``LATCH_OPEN`` below its most
        closed) the weld goes, and the hand must open below ``LATCH_CLOSE - 0.2`` before it
        cages again. The bulb then touches the table and the bin but
        not the robot. Why: with the
        BarrettHand's box finger links MuJoCo's contacts with the round glass do not stall the
        fingers -- they slide over the glass and close through it (measured with 20 g and
        250 g, sphere and capsule, cage heights 0.19-0.25 m: the inner joints always reach
        their 2.39 rad stop) -- so friction alone never turns the bulb. With the latch, the
        wrist's turn reaches the bulb through the weld, the thread and its friction are real
        MuJoCo constraints, and the bulb falls where the hand opens.
    """

    name = "bulb"
    models = ("a bulb (glass sphere r 3 cm on a neck, 40 g) welded to a screw carrier: "
              "helical coupling rise = pitch·turn/2π while engaged, thread friction, "
              "release after a (seeded random) number of turns, a socket spring push after "
              "release; the socket post (collides with the robot only) and a bin.")
    does_not_model = ("thread contact geometry, jamming, cross-threading, screwing the bulb "
                      "back in after release, electrical contact, glass breaking; the bulb's "
                      "base does not collide with the socket; with grasp_latch the fingers' "
                      "contact with the glass (the cage is a weld; the bulb then touches only "
                      "the table and the bin).")
    default_options = {"socket_pos": (0.6, 0.0, 0.25), "pitch": 0.003629,
                       "release_turns": None, "release_range": (1.5, 3.5),
                       "thread_friction": 0.1, "spring_force": 3.0, "spring_stroke": 0.006,
                       "bin": True, "bin_pos": (0.35, 0.55), "glass_mass": 0.02,
                       "glass_shape": "sphere", "grasp_latch": False}

    def build(self, spec: mujoco.MjSpec) -> None:
        add_table(spec)
        o = self.options
        rt = o["release_turns"]
        if rt is None:
            lo, hi = o["release_range"]
            rt = float(self.rng.uniform(lo, hi))
        self.release_turns = float(rt)
        x, y, z = (float(v) for v in o["socket_pos"])
        self.socket_top = np.array([x, y, z])
        wb = spec.worldbody
        post = wb.add_body(name="socket", pos=[x, y, 0])
        for gname, size, pos in (("socket_post", [0.015, z / 2 - 0.015, 0], [0, 0, z / 2 - 0.015]),
                                 ("socket_cup", [0.02, 0.015, 0], [0, 0, z - 0.015])):
            g = post.add_geom(name=gname, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=size,
                              pos=pos, rgba=[0.3, 0.3, 0.3, 1])
            g.contype, g.conaffinity = P.FIXTURE_CONTYPE, P.FIXTURE_CONAFFINITY
        carrier = wb.add_body(name="bulb_carrier", pos=[x, y, z])
        carrier.add_joint(name="bulb_rise", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1],
                          range=[-0.002, self.release_turns * o["pitch"] + 0.1])
        carrier.add_joint(name="bulb_turn", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                          range=[-0.2, 2 * math.pi * (self.release_turns + 2)],
                          frictionloss=o["thread_friction"], damping=[0.001, 0, 0])
        cg = carrier.add_geom(name="bulb_carrier_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                              size=[0.015, 0, 0], mass=1.0, rgba=[0, 0, 0, 0])
        carrier.gravcomp = 1.0  # inertia without weight
        cg.contype, cg.conaffinity = 0, 0
        bulb = wb.add_body(name="bulb", pos=[x, y, z])
        bulb.add_freejoint(name="bulb_free")
        if o["glass_shape"] == "sphere":
            glass = (mujoco.mjtGeom.mjGEOM_SPHERE, [0.03, 0, 0])
        elif o["glass_shape"] == "capsule":
            glass = (mujoco.mjtGeom.mjGEOM_CAPSULE, [0.03, 0.02, 0])
        else:
            raise ConfigurationError(f"scene 'bulb': glass_shape must be 'sphere' or "
                                     f"'capsule', not {o['glass_shape']!r}")
        for gname, gt, size, pos, mass in (
                ("bulb_base", mujoco.mjtGeom.mjGEOM_CYLINDER, [0.013, 0.01, 0], [0, 0, -0.01],
                 0.01),
                ("bulb_neck", mujoco.mjtGeom.mjGEOM_CYLINDER, [0.016, 0.015, 0],
                 [0, 0, 0.015], 0.01),
                ("bulb_glass", glass[0], glass[1], [0, 0, 0.058], float(o["glass_mass"]))):
            g = bulb.add_geom(name=gname, type=gt, size=size, pos=pos, mass=mass,
                              rgba=[0.95, 0.95, 0.8, 0.8])
            g.contype, g.conaffinity = P.OBJECT_CONTYPE, P.OBJECT_CONAFFINITY
            g.friction = [1.0, 0.01, 0.0001]
        thread = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="bulb_rise",
                                   name2="bulb_turn", objtype=mujoco.mjtObj.mjOBJ_JOINT)
        thread.name = "bulb_thread"
        thread.solref = [0.005, 1.0]
        # near-hard: MuJoCo's softness scales with the summed dof inverse weights of the
        # two joints (dominated by the light turn dof), so push the impedance close to 1
        thread.solimp = [0.9999, 0.9999, 0.001, 0.5, 2.0]
        thread.data[:5] = [0.0, o["pitch"] / (2 * math.pi), 0.0, 0.0, 0.0]
        weld = spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name1="bulb",
                                 name2="bulb_carrier", objtype=mujoco.mjtObj.mjOBJ_BODY)
        weld.name = "bulb_weld"
        # anchor 0, relpose = identity (bulb and carrier frames coincide), torquescale 1
        # (the spec default anchor is (0, 1, 0): 1 m off -- always set it)
        weld.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], dtype=float)
        weld.solref = [0.005, 1.0]
        if o["grasp_latch"]:
            # near-hard: MuJoCo's weld softness scales with the light bulb's tiny inertia, and
            # with the palm latched to it the arm tilted the bulb in its socket (the palm
            # 2.5 cm off the socket axis during a playback turn, measured)
            weld.solimp = [0.999, 0.9999, 0.001, 0.5, 2.0]
        if o["grasp_latch"]:
            latch = spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name1=GRASP_BODY,
                                      name2="bulb", objtype=mujoco.mjtObj.mjOBJ_BODY)
            latch.name = "bulb_grasp"
            latch.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], dtype=float)
            latch.solref = [0.005, 1.0]
            latch.solimp = [0.999, 0.9999, 0.001, 0.5, 2.0]
            latch.active = False
        if o["bin"]:
            add_bin(spec, o["bin_pos"])

    def bind(self, world) -> None:
        m = world.model
        self._turn_q = int(m.jnt_qposadr[m.joint("bulb_turn").id])
        self._rise_q = int(m.jnt_qposadr[m.joint("bulb_rise").id])
        self._eq = [m.equality("bulb_thread").id, m.equality("bulb_weld").id]
        self._bulb = m.body("bulb").id
        self._bulb_z = int(m.jnt_qposadr[m.joint("bulb_free").id]) + 2
        # spring force goes to qfrc_applied (free-joint z dof = world z), so it never
        # overwrites a user's World.apply_external_wrench (xfrc_applied)
        self._bulb_vz = int(m.jnt_dofadr[m.joint("bulb_free").id]) + 2

        self._latch = m.equality("bulb_grasp").id if self.options["grasp_latch"] else None
        if self._latch is not None:
            self._palm = m.body(GRASP_BODY).id
            self._bulb_geoms = [m.geom(n).id for n in ("bulb_base", "bulb_neck", "bulb_glass")]
            self._glass_off = np.array([0.0, 0.0, 0.058])

    def reset(self, world) -> None:
        world.data.eq_active[self._eq] = 1
        self.engaged = True
        self.released_at: float | None = None
        self._z_release = 0.0
        self._spring_done = False
        self.needs_step_hook = True
        self.grasped = False
        self.grasps = 0
        self._armed = True
        self._peak = 0.0
        if self._latch is not None:
            world.data.eq_active[self._latch] = 0
            self._set_contacts(world)

    # ------------------------------------------------------------------ the grasp latch
    def _set_contacts(self, world) -> None:
        """With the latch the bulb touches the table and the bin, never the robot (the latch is
        the cage; fingers inside the glass would fling it when the hand opens)."""
        m = world.model
        for g in self._bulb_geoms:
            m.geom_contype[g] = 0
            m.geom_conaffinity[g] = P.OBJECT_CONTYPE

    def _caged(self, world) -> bool:
        """The fingers closed around the glass: all inner joints past LATCH_CLOSE and the
        glass centre in the palm's grasp region (tool frame: within LATCH_RADIUS of the palm
        axis, LATCH_DEPTH below the palm base)."""
        d = world.data
        a = world.finger_inner_angles()
        if float(a.min()) < LATCH_CLOSE:
            return False
        R = d.xmat[self._palm].reshape(3, 3)
        c = d.xpos[self._bulb] + d.xmat[self._bulb].reshape(3, 3) @ self._glass_off
        r = R.T @ (c - d.xpos[self._palm])
        lo, hi = LATCH_DEPTH
        return bool(math.hypot(r[0], r[1]) < LATCH_RADIUS and lo < r[2] < hi)

    def _latch_step(self, world) -> None:
        d, m = world.data, world.model
        a = world.finger_inner_angles()
        if not self.grasped:
            if float(a.min()) < LATCH_CLOSE - 0.2:
                self._armed = True  # opened since the last latch: may cage again
            if self._armed and self._caged(world):
                # weld the bulb to the palm as a cage holds it: on the palm's axis at the
                # depth it is now, upright, keeping the palm's yaw about the bulb (the weld
                # then pulls the floating palm upright over the bulb: with the pose as it
                # was, a palm tilted 0.1 rad while the hand closed stayed tilted and the
                # unscrew could not reach its learned orientation, measured)
                Rp = d.xmat[self._palm].reshape(3, 3)
                depth = float(d.xpos[self._palm][2] - d.xpos[self._bulb][2])
                yaw = math.atan2(Rp[1, 0], Rp[0, 0])
                c, s_ = math.cos(yaw), math.sin(yaw)
                # the palm upright (z down) with this yaw, and the bulb upright
                Rp_up = np.array([[c, s_, 0.0], [s_, -c, 0.0], [0.0, 0.0, -1.0]])
                Rb = d.xmat[self._bulb].reshape(3, 3)
                byaw = math.atan2(Rb[1, 0], Rb[0, 0])
                cb, sb = math.cos(byaw), math.sin(byaw)
                Rb_up = np.array([[cb, -sb, 0.0], [sb, cb, 0.0], [0.0, 0.0, 1.0]])
                qrel = np.empty(4)
                mujoco.mju_mat2Quat(qrel, (Rp_up.T @ Rb_up).ravel())
                # (on the axis: a bulb 1.5 cm off it yanks the arm over in one step, which
                # can trip the velocity limit; welded where it was instead, the off-axis bulb
                # held the turning wrist back and every reproduction stuck in unscrew or open,
                # measured -- so the snap stays, and a safety fault fails that trial)
                m.eq_data[self._latch, :11] = [0, 0, 0, 0.0, 0.0, depth, *qrel, 1.0]
                d.eq_active[self._latch] = 1
                self._armed = False
                self._peak = float(a.mean())
                self.grasped = True
                self.grasps += 1
        else:
            self._peak = max(self._peak, float(a.mean()))
            if float(a.mean()) < self._peak - LATCH_OPEN:
                d.eq_active[self._latch] = 0
                self.grasped = False

    @property
    def turns(self) -> float:
        """Unscrewed turns so far (requires a bound world; see :meth:`state`)."""
        raise AttributeError("use state(world)")

    def state(self, world) -> dict:
        """Return ``{"turns", "rise", "engaged", "release_turns", "released_at"}``."""
        d = world.data
        return {"turns": float(d.qpos[self._turn_q]) / (2 * math.pi),
                "rise": float(d.qpos[self._rise_q]), "engaged": self.engaged,
                "release_turns": self.release_turns, "released_at": self.released_at}

    def after_step(self, world) -> None:
        d = world.data
        if self._latch is not None:
            self._latch_step(world)
        if self.engaged:
            if d.qpos[self._turn_q] >= 2 * math.pi * self.release_turns:
                d.eq_active[self._eq] = 0
                self.engaged = False
                self.released_at = float(d.time)
                self._z_release = float(d.qpos[self._bulb_z])
            return
        if self._spring_done:
            return
        dz = float(d.qpos[self._bulb_z]) - self._z_release
        o = self.options
        if dz < o["spring_stroke"]:
            d.qfrc_applied[self._bulb_vz] = o["spring_force"] * (1 - max(dz, 0.0) /
                                                                 o["spring_stroke"])
        else:
            d.qfrc_applied[self._bulb_vz] = 0.0
            self._spring_done = True  # the socket pushes once (a falling bulb is not bounced)
            self.needs_step_hook = self._latch is not None
