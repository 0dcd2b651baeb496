"""Rigid-body dynamics of a fixed-base serial chain, compiled: forward (ABA) and inverse (RNEA).

Featherstone's recursive algorithms on the constants of a Pinocchio model whose joints are
revolute (RX, RY, RZ, unaligned) or prismatic (PX, PY, PZ, unaligned), each hanging from the one
before (:class:`SerialChain`). They give what ``pin.aba`` / ``pin.rnea`` give, to round-off, each in
one compiled call that the plant's compiled step calls in turn, without Python in between.

Spatial vectors are 6-vectors (linear; angular) in the frame of joint i: motion m = (v; ω)
[m/s; rad/s] (accelerations [m/s²; rad/s²]), force f = (f; n) [N; N m]. Joint i sits in its
parent's frame at the constant placement (R⁰, p⁰) [-, m] times the joint motion: a rotation by q
about its unit axis s (revolute, S = (0; s)), R_J = 𝟙 + sin q [s]× + (1 − cos q) [s]×², or a
translation s q (prismatic, S = (s; 0)). With (R, p) the joint's resulting pose in its parent::

    motion to the child    ᶦX_p m = (Rᵀ(v + ω × p); Rᵀ ω)
    force to the parent    ᵖX*_i f = (R f; R n + p × R f)
    cross products         m × m' = (ω × v' + v × ω'; ω × ω'),   m ×* f = (ω × f; ω × n + v × f)

I_i = [[m 𝟙, −[h]×], [[h]×, I_o]] is link i's spatial inertia about the joint origin: mass m [kg],
first moment h = m c [kg m] (c the centre of mass), rotational inertia about the origin
I_o = I_c − m [c]×² [kg m²] (I_c about the centre of mass). The base accelerates as a_0 = −g
(gravity g [m/s²]). RNEA, in each joint's frame (ᶦ·), for i = 1 … n, then back::

    v_i = ᶦX_p v_p + S_i q̇_i,   c_i = v_i × S_i q̇_i,   a_i = ᶦX_p a_p + S_i q̈_i + c_i,
    f_i = I_i a_i + v_i ×* I_i v_i;   τ_i = S_iᵀ f_i + armature_i q̈_i,   f_p += ᵖX*_i f_i

ABA runs in the base frame, about its origin (Pinocchio's WORLD convention): the joints' poses
(ᵒR_i, ᵒp_i) = (ᵒR_p R, ᵒp_p + ᵒR_p p) carry S_i = (ᵒp_i × ᵒR_i s; ᵒR_i s) (revolute) or
(ᵒR_i s; 0) (prismatic) and each link's inertia there (mass m, first moment h = m ᵒc,
I_O = ᵒR I_c ᵒRᵀ + m(|ᵒc|² 𝟙 − ᵒc ᵒcᵀ)), so that a child's articulated inertia adds to its
parent's as it is, without a transform. For i = 1 … n, then back, then forward::

    v_i = v_p + S_i q̇_i,   c_i = v_i × S_i q̇_i,   I^A_i = I_i,   p^A_i = v_i ×* I_i v_i
    U_i = I^A_i S_i,   D_i = S_iᵀ U_i + armature_i,   u_i = τ_i − S_iᵀ p^A_i
    I^a_i = I^A_i − U_i U_iᵀ / D_i,   I^A_p += I^a_i,   p^A_p += p^A_i + I^a_i c_i + U_i u_i / D_i
    a'_i = a_p + c_i,   q̈_i = (u_i − U_iᵀ a'_i) / D_i,   a_i = a'_i + S_i q̈_i

Units: q [rad | m], q̇ [rad/s | m/s], q̈ [rad/s² | m/s²], τ [N m | N].

Cost: the plant runs ABA 16 times per step, so it is written for speed. In base coordinates no
articulated inertia is rotated or shifted from joint to joint; the small algebra runs on tuples
(3-vectors, row-major 3×3 matrices, symmetric 3×3 matrices as (xx, xy, xz, yy, yz, zz), spatial
6-vectors) that numba keeps in registers, in helpers inlined into the algorithms
(``inline='always'``); a zero pivot D gives inf or nan, as in NumPy (``error_model='numpy'``), which
the plant catches as a diverged step.
"""

from dataclasses import dataclass

import numba
import numpy as np
import pinocchio as pin

_REVOLUTE = ('JointModelRX', 'JointModelRY', 'JointModelRZ', 'JointModelRevoluteUnaligned')
_PRISMATIC = ('JointModelPX', 'JointModelPY', 'JointModelPZ', 'JointModelPrismaticUnaligned')

# Columns of SerialChain.joints, a row per joint: R⁰, p⁰, s, kind (0 revolute, 1 prismatic),
# armature, R⁰[s]× and R⁰[s]×² (R = R⁰ + sin q R⁰[s]× + (1 − cos q) R⁰[s]×²), m, h, I_o, c, I_c.
_ROTATION, _TRANSLATION, _AXIS, _KIND, _ARMATURE, _SINE, _VERSINE = 0, 9, 12, 15, 16, 17, 26
_MASS, _MOMENT, _INERTIA, _COM, _COM_INERTIA, _COLUMNS = 35, 36, 39, 45, 48, 54
# Workspace columns, a row per joint. ABA: S, c, p^A, U, D, u, I^A as A (symmetric), B, C
# (symmetric). RNEA: the joint's pose R, p in its parent, f.
_S, _C, _BIAS, _U, _D, _TORQUE, _IA_A, _IA_B, _IA_C, _WORK = 0, 6, 12, 18, 24, 25, 26, 32, 41, 47
_R, _P, _FORCE = 0, 9, 12


class UnsupportedModel(ValueError):
    """The model is not a fixed-base chain of the joints :class:`SerialChain` implements."""


@dataclass(frozen=True)
class SerialChain:
    """The constants of a serial chain for the compiled algorithms (module docstring).

    ``joints`` (n, 54): a row per joint (the layout of ``_ROTATION`` …); ``gravity`` (6,): g as a
    spatial acceleration (linear; angular) in the base frame [m/s², rad/s²]. A snapshot: later
    edits of the Pinocchio model do not reach it.
    """

    joints: np.ndarray
    gravity: np.ndarray

    @classmethod
    def from_model(cls, model: pin.Model) -> 'SerialChain':
        """Read the constants of ``model``.

        :raises UnsupportedModel: unless every joint is a 1-DoF revolute or prismatic joint of the
            kinds in the module docstring, with a unit axis, hanging from the previous one.
        """
        n = model.njoints - 1
        if n < 1 or model.nq != n or model.nv != n:
            raise UnsupportedModel(f'not a chain of 1-DoF joints: {n} joints, nq = {model.nq}, '
                                   f'nv = {model.nv}')
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        joints = np.zeros((n, _COLUMNS))
        for i in range(1, n + 1):
            joint, kind = model.joints[i], model.joints[i].shortname()
            if kind not in _REVOLUTE + _PRISMATIC:
                raise UnsupportedModel(f'joint {model.names[i]!r} is a {kind}: the compiled dynamics '
                                       f'implement {_REVOLUTE + _PRISMATIC}')
            if model.parents[i] != i - 1 or joint.idx_q != i - 1 or joint.idx_v != i - 1:
                raise UnsupportedModel(f'joint {model.names[i]!r} is not the {i}-th link of a chain')
            subspace = np.asarray(data.joints[i].S, dtype=float).ravel()  # (linear; angular)
            prismatic = kind in _PRISMATIC
            axis, other = (subspace[:3], subspace[3:]) if prismatic else (subspace[3:], subspace[:3])
            if abs(np.linalg.norm(axis) - 1.0) > 1e-12 or other.any():
                raise UnsupportedModel(f'joint {model.names[i]!r} has motion subspace {subspace}, '
                                       'not a unit axis of its kind')
            rotation, skew = model.jointPlacements[i].rotation, pin.skew(axis)
            inertia = model.inertias[i]
            rotational = inertia.matrix()[3:, 3:]  # I_o
            row = joints[i - 1]
            row[_ROTATION:_TRANSLATION] = rotation.ravel()
            row[_TRANSLATION:_AXIS] = model.jointPlacements[i].translation
            row[_AXIS:_KIND] = axis
            row[_KIND] = float(prismatic)
            row[_ARMATURE] = model.armature[i - 1]
            row[_SINE:_VERSINE] = (rotation @ skew).ravel()
            row[_VERSINE:_MASS] = (rotation @ skew @ skew).ravel()
            row[_MASS] = inertia.mass
            row[_MOMENT:_INERTIA] = inertia.mass * inertia.lever
            row[_INERTIA:_COM] = rotational[np.triu_indices(3)]
            row[_COM:_COM_INERTIA] = inertia.lever
            row[_COM_INERTIA:] = inertia.inertia[np.triu_indices(3)]
        return cls(joints=joints, gravity=np.asarray(model.gravity.vector, dtype=float).copy())

    @property
    def n(self) -> int:
        return self.joints.shape[0]

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M(q)⁻¹ (τ − η(q, q̇)) [rad/s² | m/s²] by :func:`aba`."""
        qdd = np.empty(self.n)
        aba(self.joints, self.gravity, _vector(q), _vector(qd), _vector(tau), qdd, workspace(self.n))
        return qdd

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """τ = M(q) q̈ + η(q, q̇) [N m | N] by :func:`rnea`."""
        tau = np.empty(self.n)
        rnea(self.joints, self.gravity, _vector(q), _vector(qd), _vector(qdd), tau, workspace(self.n))
        return tau


def _vector(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=float)


@numba.njit(cache=True)
def workspace(n: int) -> np.ndarray:
    """Scratch memory of :func:`aba` and :func:`rnea` for a chain of n joints."""
    return np.empty((n, _WORK))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _load3(rows: np.ndarray, i: int, o: int) -> tuple:
    return rows[i, o], rows[i, o + 1], rows[i, o + 2]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _load6(rows: np.ndarray, i: int, o: int) -> tuple:
    return rows[i, o], rows[i, o + 1], rows[i, o + 2], rows[i, o + 3], rows[i, o + 4], rows[i, o + 5]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _load9(rows: np.ndarray, i: int, o: int) -> tuple:
    return (rows[i, o], rows[i, o + 1], rows[i, o + 2], rows[i, o + 3], rows[i, o + 4], rows[i, o + 5],
            rows[i, o + 6], rows[i, o + 7], rows[i, o + 8])


@numba.njit(cache=True, error_model='numpy', inline='always')
def _store(rows: np.ndarray, i: int, o: int, values: tuple) -> None:
    for k in range(len(values)):
        rows[i, o + k] = values[k]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _add_into(rows: np.ndarray, i: int, o: int, values: tuple) -> None:
    for k in range(len(values)):
        rows[i, o + k] += values[k]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _cross(a: tuple, b: tuple) -> tuple:
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _dot(a: tuple, b: tuple) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _add(a: tuple, b: tuple) -> tuple:
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _scale(a: tuple, k: float) -> tuple:
    return a[0] * k, a[1] * k, a[2] * k


@numba.njit(cache=True, error_model='numpy', inline='always')
def _join(a: tuple, b: tuple) -> tuple:
    """The 6-vector (a; b)."""
    return a[0], a[1], a[2], b[0], b[1], b[2]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _scale6(a: tuple, k: float) -> tuple:
    return a[0] * k, a[1] * k, a[2] * k, a[3] * k, a[4] * k, a[5] * k


@numba.njit(cache=True, error_model='numpy', inline='always')
def _dot6(a: tuple, b: tuple) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _add6(a: tuple, b: tuple) -> tuple:
    return a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _row(m: tuple, i: int) -> tuple:
    return m[3 * i], m[3 * i + 1], m[3 * i + 2]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _mv(m: tuple, v: tuple) -> tuple:
    """m v."""
    return _dot(_row(m, 0), v), _dot(_row(m, 1), v), _dot(_row(m, 2), v)


@numba.njit(cache=True, error_model='numpy', inline='always')
def _mtv(m: tuple, v: tuple) -> tuple:
    """mᵀ v."""
    return (m[0] * v[0] + m[3] * v[1] + m[6] * v[2], m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
            m[2] * v[0] + m[5] * v[1] + m[8] * v[2])


@numba.njit(cache=True, error_model='numpy', inline='always')
def _mm(a: tuple, b: tuple) -> tuple:
    """a b: entry ij is row i of a times column j of b."""
    c0, c1, c2 = (b[0], b[3], b[6]), (b[1], b[4], b[7]), (b[2], b[5], b[8])
    r0, r1, r2 = _row(a, 0), _row(a, 1), _row(a, 2)
    return (_dot(r0, c0), _dot(r0, c1), _dot(r0, c2), _dot(r1, c0), _dot(r1, c1), _dot(r1, c2),
            _dot(r2, c0), _dot(r2, c1), _dot(r2, c2))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _sv(s: tuple, v: tuple) -> tuple:
    """S v of a symmetric S."""
    return (s[0] * v[0] + s[1] * v[1] + s[2] * v[2], s[1] * v[0] + s[3] * v[1] + s[4] * v[2],
            s[2] * v[0] + s[4] * v[1] + s[5] * v[2])


@numba.njit(cache=True, error_model='numpy', inline='always')
def _rotate_symmetric(r: tuple, s: tuple) -> tuple:
    """R S Rᵀ of a symmetric S: entry ij is r_iᵀ S r_j, r_i the rows of R."""
    r0, r1, r2 = _row(r, 0), _row(r, 1), _row(r, 2)
    u0, u1, u2 = _sv(s, r0), _sv(s, r1), _sv(s, r2)
    return _dot(r0, u0), _dot(r0, u1), _dot(r0, u2), _dot(r1, u1), _dot(r1, u2), _dot(r2, u2)


@numba.njit(cache=True, error_model='numpy', inline='always')
def _symmetric_minus_outer(s: tuple, a: tuple, b: tuple) -> tuple:
    """S − a bᵀ of a symmetric result (a ∥ b)."""
    return (s[0] - a[0] * b[0], s[1] - a[0] * b[1], s[2] - a[0] * b[2], s[3] - a[1] * b[1],
            s[4] - a[1] * b[2], s[5] - a[2] * b[2])


@numba.njit(cache=True, error_model='numpy', inline='always')
def _minus_outer(m: tuple, a: tuple, b: tuple) -> tuple:
    """M − a bᵀ."""
    return (m[0] - a[0] * b[0], m[1] - a[0] * b[1], m[2] - a[0] * b[2],
            m[3] - a[1] * b[0], m[4] - a[1] * b[1], m[5] - a[1] * b[2],
            m[6] - a[2] * b[0], m[7] - a[2] * b[1], m[8] - a[2] * b[2])


@numba.njit(cache=True, error_model='numpy', inline='always')
def _pose(joints: np.ndarray, i: int, q: float) -> tuple:
    """(R, p) of joint i in its parent at q: R⁰ R_J(q), p⁰ (revolute) or R⁰, p⁰ + R⁰ s q (prismatic)."""
    rotation, translation = _load9(joints, i, _ROTATION), _load3(joints, i, _TRANSLATION)
    if joints[i, _KIND] != 0.0:
        return rotation, _add(translation, _scale(_mv(rotation, _load3(joints, i, _AXIS)), q))
    s, v = np.sin(q), 1.0 - np.cos(q)
    k1, k2 = _load9(joints, i, _SINE), _load9(joints, i, _VERSINE)
    return ((rotation[0] + s * k1[0] + v * k2[0], rotation[1] + s * k1[1] + v * k2[1],
             rotation[2] + s * k1[2] + v * k2[2], rotation[3] + s * k1[3] + v * k2[3],
             rotation[4] + s * k1[4] + v * k2[4], rotation[5] + s * k1[5] + v * k2[5],
             rotation[6] + s * k1[6] + v * k2[6], rotation[7] + s * k1[7] + v * k2[7],
             rotation[8] + s * k1[8] + v * k2[8]), translation)


@numba.njit(cache=True, error_model='numpy', inline='always')
def _to_child(rotation: tuple, translation: tuple, m: tuple) -> tuple:
    """ᶦX_p m = (Rᵀ(v + ω × p); Rᵀ ω)."""
    w = (m[3], m[4], m[5])
    return _join(_mtv(rotation, _add((m[0], m[1], m[2]), _cross(w, translation))), _mtv(rotation, w))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _force_to_parent(rotation: tuple, translation: tuple, f: tuple) -> tuple:
    """ᵖX*_i f = (R f; R n + p × R f)."""
    linear = _mv(rotation, (f[0], f[1], f[2]))
    return _join(linear, _add(_mv(rotation, (f[3], f[4], f[5])), _cross(translation, linear)))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _rigid_times(mass: float, moment: tuple, inertia: tuple, m: tuple) -> tuple:
    """[[m 𝟙, −[h]×], [[h]×, I]] m = (m v − h × ω; h × v + I ω)."""
    v, w = (m[0], m[1], m[2]), (m[3], m[4], m[5])
    linear = _add(_scale(v, mass), _cross(w, moment))
    return _join(linear, _add(_cross(moment, v), _sv(inertia, w)))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _articulated_times(a: tuple, b: tuple, c: tuple, m: tuple) -> tuple:
    """[[A, B], [Bᵀ, C]] m = (A v + B ω; Bᵀ v + C ω), A and C symmetric."""
    v, w = (m[0], m[1], m[2]), (m[3], m[4], m[5])
    return _join(_add(_sv(a, v), _mv(b, w)), _add(_mtv(b, v), _sv(c, w)))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _cross_motion(m: tuple, n: tuple) -> tuple:
    """m × m' = (ω × v' + v × ω'; ω × ω')."""
    v, w, v_, w_ = (m[0], m[1], m[2]), (m[3], m[4], m[5]), (n[0], n[1], n[2]), (n[3], n[4], n[5])
    return _join(_add(_cross(w, v_), _cross(v, w_)), _cross(w, w_))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _cross_force(m: tuple, f: tuple) -> tuple:
    """m ×* f = (ω × f; ω × n + v × f)."""
    v, w, linear = (m[0], m[1], m[2]), (m[3], m[4], m[5]), (f[0], f[1], f[2])
    return _join(_cross(w, linear), _add(_cross(w, (f[3], f[4], f[5])), _cross(v, linear)))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _joint_motion(joints: np.ndarray, i: int, v: tuple, rate: float) -> tuple:
    """(v + S q̇, (v + S q̇) × S q̇): joint i's velocity and c for the rate q̇."""
    s = _scale(_load3(joints, i, _AXIS), rate)
    linear, angular = (v[0], v[1], v[2]), (v[3], v[4], v[5])
    if joints[i, _KIND] == 0.0:
        angular = _add(angular, s)
        return _join(linear, angular), _join(_cross(linear, s), _cross(angular, s))
    linear = _add(linear, s)
    return _join(linear, angular), _join(_cross(angular, s), (0.0, 0.0, 0.0))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _along_axis(joints: np.ndarray, i: int, m: tuple, amount: float) -> tuple:
    """m + S_i · amount."""
    s = _scale(_load3(joints, i, _AXIS), amount)
    if joints[i, _KIND] == 0.0:
        return m[0], m[1], m[2], m[3] + s[0], m[4] + s[1], m[5] + s[2]
    return m[0] + s[0], m[1] + s[1], m[2] + s[2], m[3], m[4], m[5]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _project(joints: np.ndarray, i: int, m: tuple) -> float:
    """S_iᵀ m: s times the angular half (revolute) or the linear half (prismatic)."""
    if joints[i, _KIND] == 0.0:
        return _dot(_load3(joints, i, _AXIS), (m[3], m[4], m[5]))
    return _dot(_load3(joints, i, _AXIS), (m[0], m[1], m[2]))


@numba.njit(cache=True, error_model='numpy')
def aba(joints: np.ndarray, gravity: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
        qdd: np.ndarray, work: np.ndarray) -> None:
    """qdd = M(q)⁻¹ (τ − η(q, q̇)), the articulated-body algorithm in base coordinates (module
    docstring). ``joints``, ``gravity``: :class:`SerialChain`'s; ``work``: :func:`workspace`."""
    n = joints.shape[0]
    rotation, origin = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0)
    velocity = (0.0,) * 6
    for i in range(n):
        local, translation = _pose(joints, i, q[i])
        origin = _add(origin, _mv(rotation, translation))
        rotation = _mm(rotation, local)
        axis = _mv(rotation, _load3(joints, i, _AXIS))
        if joints[i, _KIND] == 0.0:
            subspace = _join(_cross(origin, axis), axis)
        else:
            subspace = _join(axis, (0.0, 0.0, 0.0))
        motion = _scale6(subspace, qd[i])
        velocity = _add6(velocity, motion)
        mass = joints[i, _MASS]
        centre = _add(origin, _mv(rotation, _load3(joints, i, _COM)))
        moment = _scale(centre, mass)
        spin = _rotate_symmetric(rotation, _load6(joints, i, _COM_INERTIA))
        hc = _dot(moment, centre)  # I_O = ᵒR I_c ᵒRᵀ + (h · ᵒc) 𝟙 − h ᵒcᵀ
        inertia = (spin[0] + hc - moment[0] * centre[0], spin[1] - moment[0] * centre[1],
                   spin[2] - moment[0] * centre[2], spin[3] + hc - moment[1] * centre[1],
                   spin[4] - moment[1] * centre[2], spin[5] + hc - moment[2] * centre[2])
        _store(work, i, _S, subspace)
        _store(work, i, _C, _cross_motion(velocity, motion))
        _store(work, i, _BIAS, _cross_force(velocity, _rigid_times(mass, moment, inertia, velocity)))
        _store(work, i, _IA_A, (mass, 0.0, 0.0, mass, 0.0, mass))
        _store(work, i, _IA_B, (0.0, moment[2], -moment[1], -moment[2], 0.0, moment[0], moment[1],
                                -moment[0], 0.0))  # −[h]×
        _store(work, i, _IA_C, inertia)
    for i in range(n - 1, -1, -1):
        a, b, c = _load6(work, i, _IA_A), _load9(work, i, _IA_B), _load6(work, i, _IA_C)
        subspace, bias = _load6(work, i, _S), _load6(work, i, _BIAS)
        u = _articulated_times(a, b, c, subspace)
        d = _dot6(subspace, u) + joints[i, _ARMATURE]
        torque = tau[i] - _dot6(subspace, bias)
        _store(work, i, _U, u)
        work[i, _D], work[i, _TORQUE] = d, torque
        if i == 0:
            break
        u_linear, u_angular = (u[0], u[1], u[2]), (u[3], u[4], u[5])
        scaled_linear, scaled_angular = _scale(u_linear, 1.0 / d), _scale(u_angular, 1.0 / d)
        a = _symmetric_minus_outer(a, scaled_linear, u_linear)
        b = _minus_outer(b, scaled_linear, u_angular)
        c = _symmetric_minus_outer(c, scaled_angular, u_angular)
        _add_into(work, i - 1, _IA_A, a)
        _add_into(work, i - 1, _IA_B, b)
        _add_into(work, i - 1, _IA_C, c)
        pushed = _add6(bias, _articulated_times(a, b, c, _load6(work, i, _C)))
        _add_into(work, i - 1, _BIAS, _add6(pushed, _join(_scale(scaled_linear, torque),
                                                           _scale(scaled_angular, torque))))
    acceleration = (-gravity[0], -gravity[1], -gravity[2], -gravity[3], -gravity[4], -gravity[5])
    for i in range(n):
        acceleration = _add6(acceleration, _load6(work, i, _C))
        qdd[i] = (work[i, _TORQUE] - _dot6(_load6(work, i, _U), acceleration)) / work[i, _D]
        acceleration = _add6(acceleration, _scale6(_load6(work, i, _S), qdd[i]))


@numba.njit(cache=True, error_model='numpy')
def rnea(joints: np.ndarray, gravity: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
         tau: np.ndarray, work: np.ndarray) -> None:
    """tau = M(q) q̈ + η(q, q̇), the recursive Newton-Euler algorithm in joint frames (module
    docstring). ``joints``, ``gravity``: :class:`SerialChain`'s; ``work``: :func:`workspace`."""
    n = joints.shape[0]
    velocity = (0.0,) * 6
    acceleration = (-gravity[0], -gravity[1], -gravity[2], -gravity[3], -gravity[4], -gravity[5])
    for i in range(n):
        rotation, translation = _pose(joints, i, q[i])
        velocity, c = _joint_motion(joints, i, _to_child(rotation, translation, velocity), qd[i])
        moved = _to_child(rotation, translation, acceleration)
        acceleration = _add6(_along_axis(joints, i, moved, qdd[i]), c)
        mass, moment, inertia = joints[i, _MASS], _load3(joints, i, _MOMENT), _load6(joints, i, _INERTIA)
        _store(work, i, _R, rotation)
        _store(work, i, _P, translation)
        bias = _cross_force(velocity, _rigid_times(mass, moment, inertia, velocity))
        _store(work, i, _FORCE, _add6(_rigid_times(mass, moment, inertia, acceleration), bias))
    for i in range(n - 1, -1, -1):
        force = _load6(work, i, _FORCE)
        tau[i] = _project(joints, i, force) + joints[i, _ARMATURE] * qdd[i]
        if i > 0:
            pushed = _force_to_parent(_load9(work, i, _R), _load3(work, i, _P), force)
            _add_into(work, i - 1, _FORCE, pushed)
