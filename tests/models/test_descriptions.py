"""Robot descriptions as a user writes them: bad input, the on-disk kernel cache, URDF descriptions,
``teleadapt check-model`` and numeric inverse kinematics."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import sympy as sp

import teleadapt.check as check_mod
import teleadapt.models.model as model_mod
from teleadapt.cli import main
from teleadapt.models import cache as kernel_cache
from teleadapt.models.catalog import two_link
from teleadapt.models.chain import InertialLink, RevoluteJoint, RigidLink
from teleadapt.models.description import (
    URDF_FIELDS,
    DescriptionError,
    Parameter,
    RobotDescription,
    chain_description,
    urdf_description,
)
from teleadapt.models.model import ROBOTS, _side_model, initial_joints, numeric_inverse_kinematics, side_model
from teleadapt.models.urdf import URDFError, load_urdf
from teleadapt.models.urdf_writer import chain_to_urdf

L1, L2, M1, M2 = sp.symbols("l1 l2 m1 m2", real=True)


def rod(m, length):
    """A uniform rod along x (radius 0.01 m): COM at length/2, inertia about it."""
    return RigidLink(
        m, (length / 2, 0, 0), (m * sp.Rational(1, 20000), 0, 0, m * length**2 / 12, 0, m * length**2 / 12)
    )


def planar_two_link(name="probe_two_link", *, m2=1.0, links=None, joints=None, tool=(L2, 0, 0), parameters=None, **kw):
    """A small vertical-plane two-link chain (cheap to derive: about 0.3 s)."""
    joints = [RevoluteJoint((0, 0, 0)), RevoluteJoint((L1, 0, 0))] if joints is None else joints
    links = [rod(M1, L1), rod(M2, L2)] if links is None else links
    parameters = (
        (Parameter("l1", 0.4, "m"), Parameter("l2", 0.3, "m"), Parameter("m1", 2.0, "kg"), Parameter("m2", m2, "kg"))
        if parameters is None
        else parameters
    )
    kw.setdefault("task_axes", (0, 1))
    kw.setdefault("gravity_direction", (0.0, -1.0, 0.0))
    return chain_description(name, joints, links, tool, parameters, ["l1", "l2"], **kw)


def expect_description_error(field: str, fn, *args, fragments=(), **kw) -> DescriptionError:
    with pytest.raises(DescriptionError) as info:
        fn(*args, **kw)
    assert info.value.field == field, str(info.value)
    assert str(info.value).startswith(f"{field}: ")
    for fragment in fragments:
        assert fragment in str(info.value), str(info.value)
    return info.value


# -- 1. bad input -------------------------------------------------------------------------------------
def test_good_chain_is_accepted():
    """The positive control of the error cases below."""
    d = planar_two_link()
    assert (d.n, d.m) == (2, 2) and d.parameter_names == ("l1", "l2", "m1", "m2") and d.kinematic == ("l1", "l2")
    assert d.chain is not None and len(d.chain.links) == 2


def test_zero_length_chain():
    expect_description_error(
        "joints", chain_description, "empty", [], [], (0, 0, 0), [], [], fragments=("zero-length",)
    )


@pytest.mark.parametrize(
    "inertia, index",
    [
        ((-0.01, 0, 0, 0.01, 0, 0.01), 0),  # a negative eigenvalue on the diagonal
        ((0.01, 0.02, 0, 0.01, 0, 0.01), 1),  # positive diagonal, eigenvalues -0.01, 0.01, 0.03
        ((0.01, 0, 0, 0.01, 0, 0.0), 1),  # singular: a zero eigenvalue (a rod with no radius is not a point mass)
    ],
)
def test_inertia_not_positive_definite(inertia, index):
    links = [rod(M1, L1), rod(M2, L2)]
    links[index] = RigidLink(links[index].mass, links[index].com, inertia)
    err = expect_description_error(
        f"links[{index}].inertia", planar_two_link, links=links, fragments=("positive definite",)
    )
    assert "eigenvalues" in str(err)


def test_point_mass_is_not_an_inertia_error():
    links = [RigidLink(M1, (L1, 0, 0), (0,) * 6), rod(M2, L2)]
    assert planar_two_link(links=links).n == 2


@pytest.mark.parametrize(
    "where, field",
    [("joint", "joints[1].xyz[0]"), ("mass", "links[1].mass"), ("com", "links[0].com[0]"), ("tool", "tool_xyz[1]")],
)
def test_uncertain_symbol_without_nominal_value(where, field):
    ghost = sp.Symbol("l_ghost", real=True)
    kw = {}
    if where == "joint":
        kw["joints"] = [RevoluteJoint((0, 0, 0)), RevoluteJoint((ghost, 0, 0))]
    elif where == "mass":
        kw["links"] = [rod(M1, L1), RigidLink(ghost, (L2 / 2, 0, 0), rod(M2, L2).inertia)]
    elif where == "com":
        kw["links"] = [RigidLink(M1, (ghost, 0, 0), rod(M1, L1).inertia), rod(M2, L2)]
    else:
        kw["tool"] = (L2, ghost, 0)
    expect_description_error(field, planar_two_link, **kw, fragments=("'l_ghost'", "nominal", "Parameter("))


def test_declared_symbol_is_accepted():
    """The same symbol declared as a Parameter is accepted (the control of the case above)."""
    ghost = sp.Symbol("l_ghost", real=True)
    params = (
        Parameter("l1", 0.4),
        Parameter("l2", 0.3),
        Parameter("m1", 2.0),
        Parameter("m2", 1.0),
        Parameter("l_ghost", 0.05),
    )
    d = planar_two_link(tool=(L2, ghost, 0), parameters=params)
    assert "l_ghost" in d.parameter_names


@pytest.mark.parametrize("nominal", [None, math.nan, math.inf, -math.inf])
def test_parameter_without_a_finite_nominal_value(nominal):
    expect_description_error("parameters.m9", Parameter, "m9", nominal, "kg")


def test_parameter_name_must_be_an_identifier():
    expect_description_error("parameters", Parameter, "link 1.mass", 1.0)


def _urdf(path, joints, links=("base", "a", "b", "c")):
    """A URDF with the named links (each with a small inertial) and ``(name, parent, child)`` revolute joints."""
    inertial = (
        '<inertial><origin xyz="0.1 0 0"/><mass value="1"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
    )
    body = [f'<link name="{ln}">{inertial if i else ""}</link>' for i, ln in enumerate(links)]
    body += [
        f'<joint name="{j}" type="revolute"><parent link="{p}"/><child link="{c}"/>'
        f'<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/></joint>'
        for j, p, c in joints
    ]
    path.write_text('<?xml version="1.0"?>\n<robot name="r">\n' + "\n".join(body) + "\n</robot>\n")
    return path


@pytest.mark.parametrize("loader", [load_urdf, urdf_description], ids=["load_urdf", "urdf_description"])
def test_urdf_link_with_two_parents(tmp_path, loader):
    path = _urdf(tmp_path / "two_parents.urdf", [("j1", "base", "a"), ("j2", "a", "b"), ("j3", "base", "b")])
    with pytest.raises(URDFError, match=r"link 'b' has two parent joints: the links do not form a tree"):
        loader(path)


@pytest.mark.parametrize("loader", [load_urdf, urdf_description], ids=["load_urdf", "urdf_description"])
def test_urdf_loop(tmp_path, loader):
    """base -> a -> b -> c -> a: ``a`` has two parents."""
    path = _urdf(tmp_path / "loop.urdf", [("j1", "base", "a"), ("j2", "a", "b"), ("j3", "b", "c"), ("j4", "c", "a")])
    with pytest.raises(URDFError, match="do not form a tree"):
        loader(path)


def test_urdf_loop_without_root(tmp_path):
    path = _urdf(tmp_path / "ring.urdf", [("j1", "a", "b"), ("j2", "b", "c"), ("j3", "c", "a")], links=("a", "b", "c"))
    with pytest.raises(URDFError, match=r"do not form a tree with one root: roots \[\]"):
        load_urdf(path)


def test_urdf_detached_loop(tmp_path):
    path = _urdf(tmp_path / "detached_loop.urdf", [("j1", "base", "a"), ("j2", "b", "c"), ("j3", "c", "b")])
    with pytest.raises(URDFError, match="tree"):
        load_urdf(path)


@pytest.fixture(scope="module")
def spatial_urdf(tmp_path_factory):
    """The built-in spatial 3-DOF chain at its nominal values, written by chain_to_urdf."""
    desc = ROBOTS["spatial_three_dof"]
    ch = desc.chain
    assert all(isinstance(ln, RigidLink) for ln in ch.links)
    path = tmp_path_factory.mktemp("urdf") / "spatial3.urdf"
    path.write_text(chain_to_urdf("spatial3", ch.joints, ch.links, ch.tool_xyz, desc.values()))
    return path


@pytest.fixture(scope="module")
def planar_urdf(tmp_path_factory):
    d = planar_two_link()
    path = tmp_path_factory.mktemp("urdf") / "planar2.urdf"
    path.write_text(chain_to_urdf("planar2", d.chain.joints, d.chain.links, d.chain.tool_xyz, d.values()))
    return path


def test_urdf_unknown_uncertain_name(spatial_urdf):
    err = expect_description_error(
        "uncertain.nosuch.mass",
        urdf_description,
        spatial_urdf,
        uncertain=["link1.mass", "nosuch.mass"],
        fragments=("spatial3.urdf",),
    )
    assert "link1.mass" in str(err)  # the message shows what names look like


def test_urdf_two_joints_with_default_3d_task(planar_urdf):
    err = expect_description_error("task_axes", urdf_description, planar_urdf, fragments=("2 joints",))
    assert "--task-axes" in str(err)
    assert urdf_description(planar_urdf, task_axes=(0, 1)).m == 2  # choosing two axes is the way out


def test_bad_task_axes_and_task_dimension():
    expect_description_error("task_axes", planar_two_link, task_axes=(0, 3))
    expect_description_error(
        "task", RobotDescription, name="r", n=2, m=3, parameters=(), kinematic=(), build=lambda g: None, key="r"
    )


# -- 2. the on-disk kernel cache -----------------------------------------------------------------------
CONFIG = {"gravity": 9.81, "active": (False, False, False), "parameterization": "base"}


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    """An empty, enabled kernel cache; the in-process cache cleared before and after."""
    d = tmp_path / "kernels"
    monkeypatch.setenv("TELEADAPT_CACHE_DIR", str(d))
    monkeypatch.delenv("TELEADAPT_CACHE", raising=False)
    _side_model.cache_clear()
    yield d
    _side_model.cache_clear()


def entries(d):
    return sorted(d.glob("*.json")) if d.exists() else []


def kernel_inputs(side, rng):
    n = side.n
    q, qd, qdr, qddr = (rng.uniform(-np.pi, np.pi, n), *(rng.uniform(-1, 1, n) for _ in range(3)))
    p = rng.uniform(0.2, 2.0, len(side.parameter_names))
    tk = rng.uniform(0.2, 1.0, side.w)
    return {
        "h": (q, p),
        "J": (q, p),
        "J_dot": (q, qd, p),
        "M": (q, p),
        "C": (q, qd, p),
        "G": (q, p),
        "M_q": (q, p),
        "C_q": (q, qd, p),
        "G_q": (q, p),
        "Y_d": (q, qd, qdr, qddr),
        "Y_M": (q,),
        "Y_k": (q, qd),
        "J_k": (q, tk),
        "J_dot_k": (q, qd, tk),
        "dJ_k": (q, tk),
        "h_k": (q, tk),
        "theta_d": (p,),
        "theta_k": (p,),
    }


def test_cache_hit_is_fast_and_bitwise_identical(cache_dir):
    first = side_model(planar_two_link(), "environment", **CONFIG)
    assert not first.from_cache
    (path,) = entries(cache_dir)
    entry = json.loads(path.read_text())
    assert entry["format"] == kernel_cache.FORMAT == 2
    assert entry["key"] == path.stem and set(entry["kernels"]) == set(kernel_inputs(first, np.random.default_rng(0)))
    _side_model.cache_clear()
    second = side_model(planar_two_link(), "environment", **CONFIG)  # an equal description, a new object
    assert second.from_cache and second is not first
    assert entries(cache_dir) == [path]
    for name in entry["kernels"]:  # the records read back print the same texts
        assert getattr(second, name).kernel == getattr(first, name).kernel, name
        assert getattr(second, name).source == getattr(first, name).source, name
    # A hit only parses JSON and executes the stored kernels (a few ms); a miss runs the SymPy
    # derivation, base-parameter reduction and code generation (0.3-0.5 s even for this chain; the
    # ratio measured is 50-100x).  10x leaves room for a busy machine and still fails if a "hit"
    # re-derives anything.
    assert second.build_seconds * 10 < first.build_seconds, (first.build_seconds, second.build_seconds)
    assert (second.parameter_names, second.theta_d_names, second.theta_k_names) == (
        first.parameter_names,
        first.theta_d_names,
        first.theta_k_names,
    )
    rng = np.random.default_rng(1)
    for _ in range(5):
        for name, args in kernel_inputs(first, rng).items():
            a, b = getattr(first, name)(*args), getattr(second, name)(*args)
            assert np.array_equal(np.asarray(a), np.asarray(b)), name
    # the symbolic side is derived lazily on first access
    assert [str(t) for t in second.dynamic.theta] == [str(t) for t in first.dynamic.theta] == list(first.theta_d_names)
    assert second.symbolic.M.shape == (2, 2)


@pytest.mark.parametrize(
    "damage", ["not json", "broken expression", "malformed record", "misnamed record", "not a dict", "wrong key"]
)
def test_corrupt_entry_is_rederived_and_rewritten(cache_dir, damage):
    first = side_model(planar_two_link(), "environment", **CONFIG)
    (path,) = entries(cache_dir)
    good = json.loads(path.read_text())
    if damage == "not json":
        path.write_text('{"format": 1, "key": "' + path.stem[:10])  # truncated
    elif damage == "broken expression":
        m = good["kernels"]["M"]
        m = {**m, "stores": [[m["stores"][0][0], "q1 +"]] + m["stores"][1:]}
        path.write_text(json.dumps({**good, "kernels": {**good["kernels"], "M": m}}))
    elif damage == "malformed record":
        m = {k: v for k, v in good["kernels"]["M"].items() if k != "shape"}
        path.write_text(json.dumps({**good, "kernels": {**good["kernels"], "M": m}}))
    elif damage == "misnamed record":
        path.write_text(json.dumps({**good, "kernels": {**good["kernels"], "M": good["kernels"]["G"]}}))
    elif damage == "not a dict":
        path.write_text(json.dumps({**good, "kernels": list(good["kernels"].values())}))
    else:  # a valid entry stored under another entry's name
        path.write_text(json.dumps({**good, "key": "0" * 64}))
    _side_model.cache_clear()
    again = side_model(planar_two_link(), "environment", **CONFIG)
    assert not again.from_cache
    assert entries(cache_dir) == [path]
    assert json.loads(path.read_text()) == good  # rewritten, whole
    q, p = np.array([0.3, -1.2]), again.parameter_vector(planar_two_link().values())
    assert np.array_equal(again.M(q, p), first.M(q, p))
    _side_model.cache_clear()
    assert side_model(planar_two_link(), "environment", **CONFIG).from_cache


def test_entry_of_the_old_format_is_ignored(cache_dir, monkeypatch):
    """Format 1 stored Python source texts (``"sources"``); such a file, even under today's name, is not
    read as a format-2 entry of kernel records: the model is derived again and the entry rewritten."""
    first = side_model(planar_two_link(), "environment", **CONFIG)
    (path,) = entries(cache_dir)
    good = json.loads(path.read_text())
    old = {k: v for k, v in good.items() if k != "kernels"}
    old.update(format=1, sources={k: getattr(first, k).source for k in good["kernels"]})
    path.write_text(json.dumps(old))
    assert kernel_cache.load(path.stem) is None
    _side_model.cache_clear()
    again = side_model(planar_two_link(), "environment", **CONFIG)
    assert not again.from_cache
    assert json.loads(path.read_text()) == good
    # and the format is part of the key: an old entry is not even looked up under a new entry's name
    key = kernel_cache.entry_key("description", ("config",))
    monkeypatch.setattr(kernel_cache, "FORMAT", 1)
    assert kernel_cache.entry_key("description", ("config",)) != key


def test_changed_nominal_value_is_a_different_entry(cache_dir):
    a, b = planar_two_link(m2=1.0), planar_two_link(m2=1.5)
    assert a.key != b.key and a != b
    assert a == planar_two_link(m2=1.0) and hash(a) == hash(planar_two_link(m2=1.0))
    side_model(a, "environment", **CONFIG)
    (path_a,) = entries(cache_dir)
    sb = side_model(b, "environment", **CONFIG)
    assert not sb.from_cache
    paths = entries(cache_dir)
    assert len(paths) == 2 and path_a in paths
    # the side configuration is part of the key as well
    side_model(a, "environment", **{**CONFIG, "gravity": 0.0})
    assert len(entries(cache_dir)) == 3


def test_cache_off_writes_nothing(cache_dir, monkeypatch):
    monkeypatch.setenv("TELEADAPT_CACHE", "off")
    first = side_model(planar_two_link(), "environment", **CONFIG)
    assert not first.from_cache
    _side_model.cache_clear()
    assert not side_model(planar_two_link(), "environment", **CONFIG).from_cache
    assert not cache_dir.exists() or not any(cache_dir.iterdir())


# -- 3. URDF descriptions ------------------------------------------------------------------------------
def test_urdf_default_uncertain_set(spatial_urdf):
    d = urdf_description(spatial_urdf)
    assert (d.n, d.m) == (3, 3)
    inertial = {f"link{i}_{f}" for i in (1, 2, 3) for f in URDF_FIELDS}
    assert len(inertial) == 30
    # the geometry known, the tool offset uncertain: a2 (tool x), and y, z (zero in the file)
    assert set(d.parameter_names) == inertial | {"tool_x", "tool_y", "tool_z"}
    assert d.kinematic == ("tool_x", "tool_y", "tool_z")
    # the translations on request: the non-zero ones after the first joint, d0 (joint2 z) and a1 (joint3 x)
    t = urdf_description(spatial_urdf, uncertain=["inertial", "translations", "tool"])
    assert t.kinematic == ("joint2_z", "joint3_x", "tool_x", "tool_y", "tool_z")
    assert t.nominal()["joint2_z"] == ROBOTS["spatial_three_dof"].values()["d0"]
    assert all(isinstance(ln, InertialLink) for ln in d.chain.links)
    # nominal values are the URDF's numbers: mass, first moment m c and the inertia about the joint
    # origin, I_c + m (c^T c 1 - c c^T), computed here from the built-in chain the URDF was written from
    src = ROBOTS["spatial_three_dof"]
    vals = src.values()
    nom = d.nominal()
    assert (nom["tool_x"], nom["tool_y"], nom["tool_z"]) == (vals["a2"], 0.0, 0.0)
    env = {sp.Symbol(k, real=True): v for k, v in vals.items()}
    for i, ln in enumerate(src.chain.links, start=1):
        m = float(sp.sympify(ln.mass).xreplace(env))
        c = np.array([float(sp.sympify(v).xreplace(env)) for v in ln.com])
        ixx, ixy, ixz, iyy, iyz, izz = (float(sp.sympify(v).xreplace(env)) for v in ln.inertia)
        I_o = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) + m * (c @ c * np.eye(3) - np.outer(c, c))
        expected = {
            "mass": m,
            "mx": m * c[0],
            "my": m * c[1],
            "mz": m * c[2],
            "ixx": I_o[0, 0],
            "ixy": I_o[0, 1],
            "ixz": I_o[0, 2],
            "iyy": I_o[1, 1],
            "iyz": I_o[1, 2],
            "izz": I_o[2, 2],
        }
        assert nom[f"link{i}_mass"] == m  # written with repr, read back bit for bit
        for f, v in expected.items():
            assert nom[f"link{i}_{f}"] == pytest.approx(v, rel=1e-12, abs=1e-18), f"link{i}.{f}"
    # a few by hand: the turret's COM is on its axis at d0/2, the upper arm's at a1/2 along x
    assert nom["link1_mz"] == pytest.approx(vals["m1"] * vals["d0"] / 2, rel=1e-14)
    assert nom["link1_mx"] == nom["link1_my"] == 0.0
    assert nom["link2_mx"] == pytest.approx(vals["m2"] * vals["a1"] / 2, rel=1e-14)
    I_c_yy = float(sp.sympify(src.chain.links[1].inertia[3]).xreplace(env))
    assert nom["link2_iyy"] == pytest.approx(I_c_yy + vals["m2"] * (vals["a1"] / 2) ** 2, rel=1e-12)
    assert nom["link2_ixx"] == pytest.approx(float(sp.sympify(src.chain.links[1].inertia[0]).xreplace(env)), rel=1e-12)


def test_urdf_chosen_uncertain_values(spatial_urdf):
    d = urdf_description(spatial_urdf, uncertain=["link2.mass", "link3.mx", "joint3.x"])
    assert set(d.parameter_names) == {"link2_mass", "link3_mx", "joint3_x"}
    assert d.kinematic == ("joint3_x",)
    v = ROBOTS["spatial_three_dof"].values()
    assert d.nominal() == pytest.approx(
        {"link2_mass": v["m2"], "link3_mx": v["m3"] * v["a2"] / 2, "joint3_x": v["a1"]}, rel=1e-14
    )
    # values not named stay numbers: the shoulder height and the tool offset
    assert not sp.sympify(d.chain.joints[1].xyz[2]).free_symbols and float(d.chain.joints[1].xyz[2]) == v["d0"]
    assert not sp.sympify(d.chain.tool_xyz[0]).free_symbols and float(d.chain.tool_xyz[0]) == v["a2"]
    assert sp.sympify(d.chain.joints[2].xyz[0]) == sp.Symbol("joint3_x", real=True)


@pytest.mark.parametrize("uncertain", [None, ["inertial", "translations", "tool"]])
def test_urdf_model_is_the_built_in_robot(spatial_urdf, uncertain):
    """chain -> URDF -> description -> model gives the built-in robot's M, G, h back: numerically (the default,
    recursive Newton-Euler) and symbolically (uncertain translations), each against the built-in's derivation."""
    u = urdf_description(spatial_urdf, uncertain)
    ours = side_model(u, "environment", **CONFIG)
    assert ours.method == ("rnea" if uncertain is None else "symbolic")
    ref = side_model("spatial_three_dof", "environment", **CONFIG)
    pu, pr = ours.parameter_vector(u.values()), ref.parameter_vector(ROBOTS["spatial_three_dof"].values())
    rng = np.random.default_rng(4)
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-1, 1, 3)
        for name, args_u, args_r in (
            ("M", (q, pu), (q, pr)),
            ("G", (q, pu), (q, pr)),
            ("h", (q, pu), (q, pr)),
            ("C", (q, qd, pu), (q, qd, pr)),
        ):
            a, b = getattr(ours, name)(*args_u), getattr(ref, name)(*args_r)
            assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)), name
    d0, a1, a2 = ref.theta_k(pr)
    assert np.allclose(ours.theta_k(pu), (a2, 0, 0) if uncertain is None else (d0, a1, a2, 0, 0), rtol=1e-14)


def test_urdf_combined_model_has_no_vanishing_regressor_column(spatial_urdf):
    u = urdf_description(spatial_urdf)
    side = side_model(u, "environment", gravity=0.0, active=(False, False, True), parameterization="base")
    rng = np.random.default_rng(8)
    Y = np.vstack(
        [side.Y_d(rng.uniform(-np.pi, np.pi, 3), *(rng.uniform(-1, 1, 3) for _ in range(3))) for _ in range(30)]
    )
    norms = np.linalg.norm(Y, axis=0)
    vanishing = [name for name, v in zip(side.theta_d_names, norms, strict=True) if v <= 1e-12 * norms.max()]
    assert vanishing == []


# -- 4. the command line ------------------------------------------------------------------------------
def test_cli_check_model_passes(capsys):
    assert main(["check-model", "two_link_planar"]) == 0
    out = capsys.readouterr().out
    assert "all checks passed" in out and "FAIL" not in out
    assert out.startswith("two_link_planar: n = 2 joints, m = 2 task axes")


def test_cli_unknown_robot(capsys):
    assert main(["check-model", "no_such_robot"]) == 2
    captured = capsys.readouterr()
    assert "no_such_robot" in captured.err and "neither a built-in robot" in captured.err
    assert captured.out == ""


def test_cli_uncertain_on_a_built_in_robot(capsys):
    assert main(["check-model", "two_link_planar", "--uncertain", "l1"]) == 2
    err = capsys.readouterr().err
    assert "--uncertain is for URDFs" in err


def test_cli_urdf_with_too_few_joints(planar_urdf, capsys):
    assert main(["check-model", str(planar_urdf)]) == 2
    assert "task_axes" in capsys.readouterr().err


def _wrong_coriolis_arm(gravity: float = 0.0):
    """Example 1's arm with ``C + E``, ``E = l1 l2 m2 [[qd1, 0], [0, 0]]``: ``E`` is linear in the
    parameters (so the regressor derived from this C stays exact), but ``E + E^T != 0``, so
    ``M_dot - 2C`` is no longer skew-symmetric.  (``C^T`` would not do: ``M_dot - 2C`` is skew iff
    ``M_dot = C + C^T``, which transposing C leaves true.)"""
    arm = two_link.symbolic_arm(gravity)
    l1, l2, _, m2 = arm.parameters
    qd1 = arm.symbols.qd[0]
    E = sp.Matrix([[l1 * l2 * m2 * qd1, 0], [0, 0]])
    return dataclasses.replace(arm, C=arm.C + E)


def test_cli_failing_model_exits_1(capsys, cache_dir, monkeypatch):
    good = ROBOTS["two_link_planar"]
    bad = RobotDescription(
        name="two_link_wrong_C",
        n=2,
        m=2,
        parameters=good.parameters,
        kinematic=good.kinematic,
        build=_wrong_coriolis_arm,
        key="test|two_link_wrong_C|C + l1 l2 m2 qd1 e1 e1^T",
        task_labels=("x", "y"),
        home=(0.3, 1.2),
        gravity_direction=(0.0, -1.0),
    )
    assert check_mod.ROBOTS is model_mod.ROBOTS  # one registry: check.py imports the model's dict
    monkeypatch.setitem(model_mod.ROBOTS, bad.name, bad)
    assert main(["check-model", "two_link_wrong_C"]) == 1
    out = capsys.readouterr().out
    lines = {
        line.split("(tol")[1].split(")", 1)[1].strip().split("  [")[0]: line.split()[0]
        for line in out.splitlines()
        if "(tol" in line
    }
    assert lines["M_dot - 2C skew-symmetric"] == "FAIL", out
    assert lines["Y_d theta_d = M qddr + C qdr + G"] == "pass", out  # the regressor follows the (wrong) C
    assert lines["J = dh/dq"] == "pass" and lines["Y_k theta_k = J qd"] == "pass", out
    assert lines["Pinocchio: M, C qd + G, G, J"] == "skip", out  # no chain to compare with
    assert out.rstrip().endswith("SOME CHECKS FAILED")
    # the same description without the extra term passes: the failure is the term's
    ok = dataclasses.replace(bad, name="two_link_right_C", build=two_link.symbolic_arm, key="test|two_link_right_C")
    monkeypatch.setitem(model_mod.ROBOTS, ok.name, ok)
    assert main(["check-model", "two_link_right_C"]) == 0


# -- 5. numeric inverse kinematics --------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, x0",
    [
        ("planar_three_link", [0.6, 0.3]),
        ("planar_three_link", [-0.2, 0.7]),
        ("spatial_three_dof", [0.30, 0.05, 0.10]),
        ("spatial_three_dof", [0.15, -0.2, 0.25]),
    ],
)
@pytest.mark.parametrize("branch", ["positive", "negative"])
def test_numeric_inverse_kinematics_reaches_the_target(name, x0, branch):
    desc = ROBOTS[name]
    assert desc.ik is None  # these robots use the numeric solver
    q = numeric_inverse_kinematics(desc, x0, desc.values(), branch)
    assert len(q) == desc.n
    side = side_model(desc, "environment", active=(False, False, False))
    x = side.h(np.array(q), side.parameter_vector(desc.values()))
    assert np.max(np.abs(x - np.array(x0))) <= 1e-10
    assert initial_joints(desc, x0, desc.values(), branch) == q  # the registry's entry point


@pytest.mark.parametrize(
    "name, x0",
    [
        ("planar_three_link", [2.0, 0.0]),  # reach l1 + l2 + l3 = 1.0 m
        ("spatial_three_dof", [0.0, 0.0, 0.6]),  # reach d0 + a1 + a2 = 0.52 m
        ("spatial_three_dof", [1.0, 0.0, 0.0]),
    ],
)
def test_numeric_inverse_kinematics_unreachable(name, x0):
    desc = ROBOTS[name]
    with pytest.raises(ValueError, match=r"x0 = \[.*\] is not reachable"):
        numeric_inverse_kinematics(desc, x0, desc.values())


def test_numeric_inverse_kinematics_bad_target():
    desc = ROBOTS["planar_three_link"]
    with pytest.raises(ValueError, match="x0 must be 2 finite numbers"):
        numeric_inverse_kinematics(desc, [0.5, 0.2, 0.1], desc.values())
    with pytest.raises(ValueError, match="x0 must be 2 finite numbers"):
        numeric_inverse_kinematics(desc, [0.5, math.nan], desc.values())
