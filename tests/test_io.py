"""gear.io: ArtGS save/load round trip, camera conventions, PARIS reading, one test per bad input."""
from __future__ import annotations

import json
import os
import shutil
import struct
import zlib

import numpy as np
import pytest
from PIL import Image

from gear.io import Camera, Scene, SceneError, StateData, Views, load_scene, save_scene
from gear.io.types import opengl_to_opencv

H, W = 16, 16


def _look_at_gl(eye, target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """[4, 4] OpenGL c2w (camera looks along -z)."""
    eye, target, up = map(np.asarray, (eye, target, up))
    back = (eye - target) / np.linalg.norm(eye - target)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, np.cross(back, right), back, eye
    return T


def _views(rng, n: int, with_regions: bool) -> Views:
    cams = tuple(Camera(W, H, 14.0, 15.0, W / 2, H / 2, opengl_to_opencv(_look_at_gl((2.0 + i, 0.5 * i, 1.0))))
                 for i in range(n))
    rgb = rng.integers(0, 256, (n, H, W, 3)).astype(np.float32) / 255.0  # 8-bit exact
    alpha = np.zeros((n, H, W), np.float32)
    alpha[:, 3:13, 2:14] = 1.0
    alpha[:, 3, 2:14] = np.float32(100) / 255.0  # soft edge below 0.5 -> depth 0 there
    u = np.arange(W)[None, :]
    depth = np.broadcast_to(np.float32(1.5) + np.float32(0.001) * (3 * u + np.arange(H)[:, None]), (n, H, W)).copy()
    depth = (np.rint(depth * 1000) / 1000).astype(np.float32)  # a tilted plane at mm precision
    depth[alpha < 0.5] = 0.0
    regions = rng.integers(0, 5, (n, H, W)).astype(np.int32) if with_regions else None
    return Views(cams, rgb, alpha, depth, regions, tuple(f"{i:04d}" for i in range(n)))


def _scene(seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    return Scene("", (StateData("start", _views(rng, 2, True), _views(rng, 1, True)),
                      StateData("end", _views(rng, 2, False), _views(rng, 1, False))))


@pytest.fixture
def saved(tmp_path) -> str:
    d = str(tmp_path / "obj")
    save_scene(_scene(), d)
    return d


def _edit_json(path, fn) -> None:
    with open(path) as f:
        meta = json.load(f)
    fn(meta)
    with open(path, "w") as f:
        json.dump(meta, f)


def _raises(root: str, *fragments: str, **kw) -> SceneError:
    with pytest.raises(SceneError) as ei:
        load_scene(root, **kw)
    msg = str(ei.value)
    for frag in fragments:
        assert frag in msg, msg
    return ei.value


def test_round_trip_exact(saved):
    src, got = _scene(), load_scene(saved)
    assert got.format == "artgs" and got.notes == ()
    for s in range(2):
        for split in ("train", "test"):
            a, b = getattr(src.states[s], split), getattr(got.states[s], split)
            assert len(a) == len(b) and a.names == b.names
            np.testing.assert_array_equal(a.rgb, b.rgb)
            np.testing.assert_array_equal(a.alpha, b.alpha)
            np.testing.assert_array_equal(a.depth, b.depth)
            if a.regions is None:
                assert b.regions is None
            else:
                np.testing.assert_array_equal(a.regions, b.regions)
            for ca, cb in zip(a.cameras, b.cameras):
                assert (ca.width, ca.height) == (cb.width, cb.height)
                np.testing.assert_allclose([ca.fx, ca.fy, ca.cx, ca.cy], [cb.fx, cb.fy, cb.cx, cb.cy], rtol=1e-12)
                np.testing.assert_allclose(ca.c2w, cb.c2w, atol=1e-12)
    again = str(os.path.join(os.path.dirname(saved), "again"))
    save_scene(got, again)
    for rel in ("start/train/depth/0001.png", "start/train/rgba/0000.png", "start/test/mask/0000.npy"):
        with open(os.path.join(saved, rel), "rb") as f1, open(os.path.join(again, rel), "rb") as f2:
            assert f1.read() == f2.read(), rel


def test_depth_quantised_to_mm_and_zero_outside_alpha(tmp_path):
    sc = _scene()
    v = sc.states[0].train
    noisy = v.depth + np.float32(0.0004) * (v.depth > 0)
    noisy[:, 5, 5] = 2.0  # inside foreground: kept
    noisy[:, 0, 0] = 2.0  # background: zeroed on load
    sc2 = Scene("", (StateData("start", Views(v.cameras, v.rgb, v.alpha, noisy, v.regions, v.names), sc.states[0].test),
                     sc.states[1]))
    got = load_scene(save_scene(sc2, str(tmp_path / "q"))).states[0].train
    assert np.abs(got.depth - noisy * (v.alpha >= 0.5)).max() <= 0.0005 + 1e-6
    assert np.all(got.depth[:, 0, 0] == 0) and np.allclose(got.depth[:, 5, 5], 2.0)


def test_opengl_json_becomes_opencv_and_backprojects(tmp_path, saved):
    """A camera 2 units above the plane z = 0 looking down: the depth 2 map lands on z = 0."""
    c2w_gl = _look_at_gl((0.3, -0.2, 2.0), target=(0.3, -0.2, 0.0), up=(0.0, 1.0, 0.0))
    d = tmp_path / "obj"
    _edit_json(d / "transforms_train_start.json", lambda m: m["frames"][0].__setitem__("transform_matrix", c2w_gl.tolist()))
    depth = np.full((H, W), 2000, np.uint16)
    Image.fromarray(depth).save(d / "start/train/depth/0000.png")
    cam = load_scene(str(d)).states[0].train.cameras[0]
    np.testing.assert_allclose(cam.c2w, c2w_gl @ np.diag([1.0, -1.0, -1.0, 1.0]))
    np.testing.assert_allclose(cam.c2w[:3, 2], [0, 0, -1], atol=1e-12)  # OpenCV +z = viewing direction
    pts = cam.backproject(load_scene(str(d)).states[0].train.depth[0])
    fg = load_scene(str(d)).states[0].train.alpha[0] >= 0.5
    np.testing.assert_allclose(pts[fg][:, 2], 0.0, atol=1e-6)
    with open(d / "transforms_train_start.json") as f:
        ax = json.load(f)["camera_angle_x"]
    assert cam.fx == pytest.approx(0.5 * W / np.tan(ax / 2)) and cam.cx == W / 2 and cam.cy == H / 2


def test_file_path_without_extension_and_missing_test_split(saved):
    _edit_json(os.path.join(saved, "transforms_train_end.json"),
               lambda m: [f.__setitem__("file_path", f["file_path"][:-4]) for f in m["frames"]])
    os.remove(os.path.join(saved, "transforms_test_end.json"))
    got = load_scene(saved)
    assert len(got.states[1].train) == 2 and len(got.states[1].test) == 0
    assert any("transforms_test_end.json missing" in n for n in got.notes)
    assert len(load_scene(saved, load_test=False).states[0].test) == 0


def test_missing_json(saved):
    os.remove(os.path.join(saved, "transforms_train_start.json"))
    _raises(saved, "transforms_train_start.json: missing")


def test_corrupt_json(saved):
    with open(os.path.join(saved, "transforms_train_end.json"), "w") as f:
        f.write('{"camera_angle_x": 0.7, "frames": [')
    _raises(saved, "transforms_train_end.json: corrupt json")


def test_missing_image_and_depth_all_reported(saved):
    os.remove(os.path.join(saved, "start/train/depth/0001.png"))
    os.remove(os.path.join(saved, "end/train/rgba/0000.png"))
    err = _raises(saved, "missing file start/train/depth/0001.png", "missing image end/train/rgba/0000.png")
    assert len(err.problems) == 2


def test_depth_size_mismatch(saved):
    Image.fromarray(np.full((8, 8), 1500, np.uint16)).save(os.path.join(saved, "end/train/depth/0001.png"))
    _raises(saved, "depth is 8x8 but the image is 16x16")


def test_non_rigid_camera(saved):
    def scale(m):
        m["frames"][1]["transform_matrix"] = (np.array(m["frames"][1]["transform_matrix"]) @ np.diag([2.0, 1, 1, 1])).tolist()
        m["frames"][0]["transform_matrix"][3] = [0.0, 0.0, 0.5, 1.0]
    _edit_json(os.path.join(saved, "transforms_train_start.json"), scale)
    _raises(saved, "frame 1: non-rigid camera matrix: rotation not orthonormal", "frame 0: non-rigid", "last row")


def test_reflection_camera_refused(saved):
    _edit_json(os.path.join(saved, "transforms_test_start.json"), lambda m: m["frames"][0].__setitem__(
        "transform_matrix", (np.array(m["frames"][0]["transform_matrix"]) @ np.diag([-1.0, 1, 1, 1])).tolist()))
    _raises(saved, "det(R) = -1")


def test_empty_foreground(saved):
    p = os.path.join(saved, "start/train/rgba/0001.png")
    arr = np.array(Image.open(p))
    arr[..., 3] = 0
    Image.fromarray(arr).save(p)
    _raises(saved, "frame 1: empty foreground")


def test_truncated_image_is_corrupt(saved):
    p = os.path.join(saved, "end/train/rgba/0001.png")
    with open(p, "rb") as f:
        data = f.read()
    with open(p, "wb") as f:
        f.write(data[: len(data) // 2])
    _raises(saved, "transforms_train_end.json frame 1: corrupt image end/train/rgba/0001.png")


def test_state_without_views(saved):
    _edit_json(os.path.join(saved, "transforms_train_end.json"), lambda m: m.__setitem__("frames", []))
    _raises(saved, "state 'end' has no train views")


def test_path_traversal_refused(saved, tmp_path):
    Image.fromarray(np.zeros((H, W, 4), np.uint8)).save(tmp_path / "outside.png")
    _edit_json(os.path.join(saved, "transforms_train_start.json"),
               lambda m: m["frames"][0].__setitem__("file_path", "../outside.png"))
    _edit_json(os.path.join(saved, "transforms_train_end.json"),
               lambda m: m["frames"][0].__setitem__("file_path", str(tmp_path / "outside.png")))
    _raises(saved, "'../outside.png' escapes the scene folder", "outside.png' escapes the scene folder")


def _png_with_header_size(path: str, w: int, h: int) -> None:
    """A PNG whose IHDR claims w x h (the pixel data is 1 byte: decoding would fail or explode)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00")) + chunk(b"IEND", b""))


def test_absurd_image_size_refused_before_allocation(saved):
    _png_with_header_size(os.path.join(saved, "start/train/rgba/0000.png"), 200_000, 200_000)  # 160 GB as RGBA
    _raises(saved, "frame 0: absurd image size")
    _raises(saved, "absurd image size 16x16 refused (max_pixels=100)", max_pixels=100)


def test_pickled_region_map_refused(saved):
    obj = np.empty((H, W), dtype=object)
    obj[:] = 1
    np.save(os.path.join(saved, "start/train/mask/0001.npy"), obj, allow_pickle=True)
    _raises(saved, "holds pickled objects; refused")


def test_region_map_shape_checked(saved):
    np.save(os.path.join(saved, "start/test/mask/0000.npy"), np.zeros((4, 4), np.uint16))
    _raises(saved, "region map start/test/mask/0000.npy has shape (4, 4)")


def test_no_capture_at_all(tmp_path):
    _raises(str(tmp_path), "no capture found")


def test_save_refuses_to_clobber_and_off_centre(saved):
    with pytest.raises(FileExistsError):
        save_scene(_scene(), saved)
    save_scene(_scene(1), saved, overwrite=True)
    np.testing.assert_array_equal(load_scene(saved).states[0].train.rgb, _scene(1).states[0].train.rgb)
    v = _scene().states[0].train
    c = v.cameras[0]
    off = Views((Camera(W, H, c.fx, c.fy, 3.0, c.cy, c.c2w),) + v.cameras[1:], v.rgb, v.alpha, v.depth)
    with pytest.raises(ValueError, match="principal point"):
        save_scene(Scene("", (StateData("start", off, v), StateData("end", v, v))), saved + "_x")


def _write_paris(root, rng, with_depth: bool) -> dict:
    """A PARIS capture (start/end, train + val), returns the expected c2w (GL) per (state, key)."""
    K = [[14.0, 0.0, W / 2], [0.0, 15.0, H / 2], [0.0, 0.0, 1.0]]
    expected = {}
    for state in ("start", "end"):
        for split in ("train", "val"):
            cams = {"K": K}
            os.makedirs(root / state / split / "depth", exist_ok=True)
            for i in range(2):
                key = f"{i:04d}"
                c2w = _look_at_gl((2.0, 1.0 + i, 1.0))
                cams[key] = c2w.tolist()
                expected[(state, split, key)] = c2w
                rgba = np.concatenate([rng.integers(0, 256, (H, W, 3)), np.full((H, W, 1), 255)], -1).astype(np.uint8)
                Image.fromarray(rgba).save(root / state / split / f"{key}.png")
                if with_depth:
                    Image.fromarray(np.full((H, W), 1234, np.uint16)).save(root / state / split / "depth" / f"{key}.png")
            with open(root / state / f"camera_{split}.json", "w") as f:
                json.dump(cams, f)
    return expected


def test_paris_format(tmp_path):
    root = tmp_path / "paris"
    expected = _write_paris(root, np.random.default_rng(0), with_depth=False)
    sc = load_scene(str(root))
    assert sc.format == "paris"
    assert any("camera_val.json as the test split" in n for n in sc.notes)
    assert any("no depth map" in n for n in sc.notes)
    cam = sc.states[1].test.cameras[1]
    np.testing.assert_allclose(cam.c2w, opengl_to_opencv(expected[("end", "val", "0001")]))
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (14.0, 15.0, W / 2, H / 2)
    assert sc.states[0].train.rgb.shape == (2, H, W, 3) and np.all(sc.states[0].train.depth == 0)
    _raises(str(root), "missing file start/train/depth/0000.png", require_depth=True)
    os.remove(root / "end" / "camera_val.json")
    sc = load_scene(str(root))
    assert len(sc.states[1].test) == 0 and any("end/camera_test.json missing" in n for n in sc.notes)
    shutil.rmtree(root / "end")
    _raises(str(root), "state folder 'end' missing")


def test_paris_with_depth_and_bad_key(tmp_path):
    root = tmp_path / "paris"
    _write_paris(root, np.random.default_rng(1), with_depth=True)
    sc = load_scene(str(root))
    assert np.allclose(sc.states[0].train.depth, 1.234) and not any("depth" in n for n in sc.notes)
    _edit_json(root / "end" / "camera_train.json", lambda m: m.__setitem__("../../../etc/passwd", np.eye(4).tolist()))
    _raises(str(root), "escapes the split folder")
