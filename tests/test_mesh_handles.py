"""Closed state and handle detection on part meshes (gear.mesh.handles): on densified procedural parts
the closed state is the shut / pushed-in one, a bar handle is found within 1 cm of its true centre (the
grasp sits on the bar's fused top: 6 mm off the middle of a 12 mm bar) in the canonical frame whichever
state that is, and a part with no handle gets the point farthest from its hinge."""
import numpy as np
import pytest
import trimesh

from benchgen import procedural
from gear.io.result import JointResult
from gear.mesh.handle_settings import HandleSettings
from gear.mesh.handles import closed_state, find_handles


def _dense(mesh, size: float) -> trimesh.Trimesh:
    """A fused-mesh stand-in: ``mesh`` subdivided to edges under ``size`` (flat faces get inner vertices)."""
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, size)
    return trimesh.Trimesh(v, f, process=False)


def _as_result(obj, canonical: str):
    """(JointResults as a reconstruction writes them: value 0 in ``canonical``, transform canonical ->
    other; {(part, state): dense mesh}; object size)."""
    diag = obj.diagonal()
    other = "start" if canonical == "end" else "end"
    meshes = {(i, st): _dense(m, 0.015 * diag) for st in obj.states for i, m in enumerate(obj.posed_meshes(st))}
    joints = []
    for j in obj.joints:
        q = {st: j.state_values[st] - j.state_values[canonical] for st in obj.states}
        T = j.transform(j.state_values[other]) @ np.linalg.inv(j.transform(j.state_values[canonical]))
        joints.append(JointResult(part=j.child, type=j.type, axis=tuple(j.axis), origin=tuple(j.origin),
                                  state_values=q, transform=tuple(map(tuple, T))))
    return joints, meshes, diag


def _true_position(obj, part: int, state: str) -> np.ndarray:
    T = obj.part_transforms(state)[part]
    return T[:3, :3] @ obj.parts[part].handle.position + T[:3, 3]


@pytest.fixture(scope="module", params=["cabinet_door", "drawer"])
def case(request):
    return request.param, procedural.make(request.param, seed=0)


@pytest.mark.parametrize("canonical", ["end", "start"])
def test_bar_handle_found_in_the_canonical_frame(case, canonical):
    name, obj = case
    joints, meshes, diag = _as_result(obj, canonical)
    out, handles, evidence = find_handles(joints, meshes, canonical, diag)
    assert [j.closed_state for j in out] == ["start"]  # shut door / pushed-in drawer
    (h,) = handles
    assert h.part == 1 and h.source == "protrusion"
    assert np.linalg.norm(np.subtract(h.position, _true_position(obj, 1, canonical))) < 0.01
    true = obj.parts[1].handle
    R = obj.part_transforms(canonical)[1][:3, :3]
    assert np.dot(h.approach, R @ true.approach) > 0.99  # into the face
    assert abs(np.dot(h.axis, R @ true.axis)) > 0.95  # fingers close across the bar
    assert abs(h.width - true.width) < 0.005 and abs(h.standoff - true.standoff) < 0.005
    assert abs(h.length - true.length) < 0.15 * true.length
    assert evidence["dynamic_1"]["closed_state"] == "start"


def test_no_protrusion_gives_the_far_edge():
    """A laptop lid has no handle: the grasp is on its outer face, at the edge away from the hinge."""
    obj = procedural.make("laptop", seed=0)
    joints, meshes, diag = _as_result(obj, "end")
    out, (h,), _ = find_handles(joints, meshes, "end", diag)
    assert out[0].closed_state == "start" and h.source == "far_edge" and h.standoff == 0.0
    lid = obj.posed_meshes("end")[1]
    j = obj.joints[0]

    def radial(p):  # distance from the hinge line (its own rotation keeps it in place)
        return np.linalg.norm(np.cross(np.asarray(p) - j.origin, j.axis), axis=-1)

    assert radial(h.position) > 0.9 * radial(lid.vertices).max()  # near the free edge
    assert np.linalg.norm(lid.nearest.on_surface([h.position])[1]) < 0.01 * diag  # on the lid
    # nothing to pinch: the fingers close along the free edge, so both pads land on the lid, none past it
    assert abs(np.dot(h.axis, j.axis / np.linalg.norm(j.axis))) > 0.99


def test_closed_state_is_the_one_nearest_the_static_body():
    obj = procedural.make("drawer", seed=0)
    posed = {st: obj.posed_meshes(st) for st in obj.states}
    static = posed["start"][0].sample(4000, seed=0)
    closed, scores = closed_state({st: _dense(m[1], 0.02) for st, m in posed.items()}, static, obj.diagonal())
    assert closed == "start" and scores["start"]["near"] > scores["end"]["near"]


def test_degenerate_parts_get_nothing():
    obj = procedural.make("drawer", seed=0)
    joints, meshes, diag = _as_result(obj, "end")
    tiny = {k: (trimesh.creation.box(extents=[0.01] * 3) if k[0] == 1 else m) for k, m in meshes.items()}
    out, handles, evidence = find_handles(joints, tiny, "end", diag)
    assert handles == () and out[0].closed_state is None and evidence == {}


def test_settings_nest_under_mesh():
    """[mesh.handles] / --set mesh.handles.X=V reach the detector's settings."""
    from gear.mesh.tsdf import MeshSettings
    from gear_twin.config import apply_overrides, parse_set

    s = apply_overrides(MeshSettings(), parse_set(["mesh.handles.high_frac=0.02"])["mesh"])
    assert s.handles.high_frac == 0.02 and s.handles.link_frac == MeshSettings().handles.link_frac


def test_a_bar_that_fused_away_is_found_from_its_surfels():
    """A thin bar the reconstruction rendered half-transparent leaves no bump on the fused door, but its
    surfels stand in front of the face: with them the handle is found on the bar; without, the far edge."""
    obj = procedural.make("cabinet_door", seed=0)
    joints, meshes, diag = _as_result(obj, "start")
    def panel_of(m):  # the door without its bar and posts (vertices merged so the solids come apart)
        return max(trimesh.Trimesh(m.vertices, m.faces).split(only_watertight=False), key=lambda p: p.area)

    flat = {k: (panel_of(m) if k[0] == 1 else m) for k, m in meshes.items()}
    panel = flat[(1, "start")]
    bar = obj.posed_meshes("start")[1]
    pts = bar.sample(6000, seed=1)
    pts = pts[np.linalg.norm(panel.nearest.on_surface(pts)[1][:, None], axis=1) > 0.01]  # off the panel
    surfels = {1: (pts, np.full(len(pts), 0.3 * bar.area / 6000))}  # opacity 0.3
    _, (h,), _ = find_handles(joints, flat, "start", diag)
    assert h.source == "far_edge"
    _, (h,), _ = find_handles(joints, flat, "start", diag, surfels=surfels)
    assert h.source == "protrusion"
    assert np.linalg.norm(np.subtract(h.position, _true_position(obj, 1, "start"))) < 0.01


def test_a_sliding_panel_is_grasped_on_its_face_not_its_end_edge():
    """A panel slides in its own plane, so the face along its motion is its thin end edge; a stub of track
    there is no handle. With none on the broad face the grasp is the front face's centre."""
    panel = trimesh.util.concatenate([trimesh.creation.box(bounds=[[-0.25, -0.01, 0.0], [0.25, 0.0, 0.8]]),
                                      trimesh.creation.box(bounds=[[0.25, -0.01, 0.0], [0.285, 0.0, 0.06]])])
    static = trimesh.util.concatenate([trimesh.creation.box(bounds=[[-0.6, 0.02, -0.05], [0.6, 0.04, 0.9]]),
                                       trimesh.creation.box(bounds=[[-0.3, -0.05, -0.05], [-0.28, 0.04, 0.9]])])
    shift = np.eye(4)
    shift[0, 3] = 0.3
    meshes = {(0, st): _dense(static, 0.02) for st in ("start", "end")}
    meshes.update({(1, "start"): _dense(panel, 0.015), (1, "end"): _dense(panel.copy().apply_transform(shift), 0.015)})
    j = JointResult(part=1, type="prismatic", axis=(1.0, 0.0, 0.0), origin=(0.0, 0.0, 0.0),
                    state_values={"start": 0.0, "end": 0.3}, transform=tuple(map(tuple, shift)))
    _, (h,), _ = find_handles([j], meshes, "start", 1.3)
    assert h.source == "far_edge" and np.allclose(h.approach, [0.0, 1.0, 0.0], atol=0.02)  # onto the front face
    assert abs(h.axis[2]) > 0.99  # the fingers close along its long (vertical) side
    _, (h,), _ = find_handles([j], meshes, "start", 1.3, HandleSettings(panel_frac=0.0))
    assert h.source == "protrusion" and h.approach[0] < -0.99  # read as a plain slide: the end edge's stub


@pytest.mark.parametrize("head", [1, 2])
def test_a_protrusion_whose_head_is_one_or_two_vertices_still_gets_a_frame(head):
    """The bar's head (vertices standing off over ``top_frac`` of its height) can be one or two vertices
    (a spike of the fused mesh): no in-face shape. The frame then comes from the whole protrusion, with
    its fingers across its long side, instead of an IndexError that ends the build."""
    from gear.mesh.handle_faces import OuterFace
    from gear.mesh.handles import protrusion_handle
    face = OuterFace(normal=np.array([0.0, -1.0, 0.0]), level=0.0, points=np.zeros((3, 3)), size=1.0, area=0.1)
    bar = np.array([[x, -0.01, 0.0] for x in np.linspace(-0.05, 0.05, 4)])  # [4, 3] a few fused vertices
    spike = np.array([[0.0, -0.03, 0.0], [0.001, -0.03, 0.0]])[:head]  # [head, 3] the head alone
    f = protrusion_handle(np.r_[bar, spike], face)
    assert np.all(np.isfinite(f["position"])) and np.allclose(f["approach"], [0.0, 1.0, 0.0])
    assert abs(f["axis"][2]) > 0.99  # across the bar, which runs along x
    assert f["length"] > 0.08 and f["standoff"] > 0.01


def test_a_protrusion_of_one_vertex_gets_a_frame():
    """A protrusion fused into a single vertex has no in-face shape at all: the frame still comes out finite
    (found on a retry's part whose protrusion search kept one vertex; it was an IndexError)."""
    from gear.mesh.handle_faces import OuterFace
    from gear.mesh.handles import protrusion_handle
    face = OuterFace(normal=np.array([0.0, -1.0, 0.0]), level=0.0, points=np.zeros((3, 3)), size=1.0, area=0.1)
    f = protrusion_handle(np.array([[0.02, -0.03, 0.1]]), face)
    assert np.allclose(f["position"], [0.02, -0.03, 0.1]) and np.allclose(f["approach"], [0.0, 1.0, 0.0])
    assert np.isclose(np.linalg.norm(f["axis"]), 1.0) and abs(f["axis"][1]) < 1e-9  # in the face
