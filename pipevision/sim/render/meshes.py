"""Triangle meshes of the scene objects, as open3d tensor meshes in the world frame."""

from __future__ import annotations

from typing import Any

import numpy as np
import open3d as o3d

from pipevision.errors import ConfigError
from pipevision.sim.render.scene import Board, Cable, Clutter, Part, Pipe, Rock
from pipevision.transforms import make_T, rot_z


def _to_tensor(mesh: o3d.geometry.TriangleMesh, T_world_mesh: np.ndarray) -> Any:
    mesh.transform(T_world_mesh)
    return o3d.t.geometry.TriangleMesh.from_legacy(mesh)


def _frame_with_z(z: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose third column is the unit vector `z`."""
    z = z / np.linalg.norm(z)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _split(length_m: float, step_m: float = 0.05) -> int:
    """Rings along a cylinder so its triangles are short: long slivers make ray casting slow."""
    return max(1, int(np.ceil(length_m / step_m)))


def pipe_mesh(pipe: Pipe, segments: int = 256) -> Any:
    """Closed cylinder mesh of `pipe` with flat end caps, in `world`."""
    mesh = o3d.geometry.TriangleMesh.create_cylinder(
        radius=pipe.radius_m, height=pipe.length_m, resolution=segments, split=_split(pipe.length_m)
    )
    T = make_T(_frame_with_z(pipe.direction_world), pipe.center_world)
    return _to_tensor(mesh, T)


def board_mesh(board: Board, T_world_board: np.ndarray, thickness_m: float = 0.005) -> Any:
    """Thin box of the checkerboard, its printed face on the board's z = 0 plane, in `world`."""
    s, m = board.square_m, board.margin_squares * board.square_m
    x0, y0 = -s - m, -s - m
    ex, ey = (board.cols + 1) * s + 2 * m, (board.rows + 1) * s + 2 * m
    mesh = o3d.geometry.TriangleMesh.create_box(ex, ey, thickness_m)
    return _to_tensor(mesh, T_world_board @ make_T(np.eye(3), (x0, y0, 0.0)))


def board_extent(board: Board) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the squares (without margin) in the board frame [m]."""
    s = board.square_m
    return -s, board.cols * s, -s, board.rows * s


def shape_mesh(kind: str, size: tuple[float, ...], T_world_shape: np.ndarray) -> Any:
    """Mesh of a URDF collision primitive (box, cylinder along z, sphere), centred on its frame."""
    if kind == "box":
        mesh = o3d.geometry.TriangleMesh.create_box(width=size[0], height=size[1], depth=size[2])
        T = T_world_shape @ make_T(np.eye(3), -np.asarray(size) / 2.0)
    elif kind == "cylinder":
        mesh = o3d.geometry.TriangleMesh.create_cylinder(
            radius=size[0], height=size[1], resolution=48, split=_split(size[1])
        )
        T = T_world_shape
    elif kind == "sphere":
        mesh = o3d.geometry.TriangleMesh.create_sphere(radius=size[0], resolution=16)
        T = T_world_shape
    else:
        raise ConfigError(
            f"unknown collision shape kind {kind!r}; expected box, cylinder or sphere"
        )
    return _to_tensor(mesh, T)


def mesh_vertices(mesh: Any) -> np.ndarray:
    """(N, 3) float64 vertices of an open3d tensor mesh."""
    return np.asarray(mesh.vertex.positions.numpy(), dtype=float)


def cast_rays(rc: Any, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cast rays (N, 6) float32 [origin, direction] on one core: t_hit, geometry ids, normals.

    t_hit is in units of the direction's length (inf on a miss); an id of a miss is invalid.
    """
    hit = rc.cast_rays(
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, np.float32)), nthreads=1
    )
    return hit["t_hit"].numpy(), hit["geometry_ids"].numpy(), hit["primitive_normals"].numpy()


def rock_mesh(rock: Rock, resolution: int = 10) -> Any:
    """A lumpy ellipsoid: a sphere's vertices moved radially by a few random lobes, in `world`."""
    mesh = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=resolution)
    V = np.asarray(mesh.vertices)
    rng = np.random.default_rng(rock.seed)
    lobes = rng.normal(size=(5, 3))
    lobes /= np.linalg.norm(lobes, axis=1, keepdims=True)
    bump = (np.maximum(V @ lobes.T, 0.0) ** 3 * rng.uniform(0.5, 1.0, 5)).sum(axis=1)
    V = V * (1.0 + rock.roughness * (bump - bump.mean()))[:, None] * np.asarray(rock.size_m)
    mesh.vertices = o3d.utility.Vector3dVector(V)
    return _to_tensor(mesh, make_T(rot_z(rock.yaw_rad), rock.center_world))


def cable_mesh(cable: Cable, sides: int = 12, step_m: float = 0.05) -> Any:
    """A tube of the cable's radius along its polyline (resampled every step_m), open-ended."""
    P = np.asarray(cable.points_world, float)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.linspace(0.0, s[-1], max(2, int(np.ceil(s[-1] / step_m)) + 1))
    C = np.column_stack([np.interp(q, s, P[:, k]) for k in range(3)])
    tangent = np.gradient(C, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    ring = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    verts = []
    for c, t in zip(C, tangent, strict=True):
        R = _frame_with_z(t)
        circle = np.column_stack([np.cos(ring), np.sin(ring), np.zeros(sides)]) * cable.radius_m
        verts.append(c + circle @ R.T)
    V = np.concatenate(verts)
    tris = []
    for i in range(len(C) - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            tris += [[a, b + sides, b], [a, a + sides, b + sides]]
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(np.asarray(tris, np.int32))
    )
    return _to_tensor(mesh, np.eye(4))


def clutter_mesh(item: Clutter) -> Any:
    """The mesh of one pipe-free object (rock, cable or rope, vehicle part), in `world`."""
    if isinstance(item, Rock):
        return rock_mesh(item)
    if isinstance(item, Cable):
        return cable_mesh(item)
    assert isinstance(item, Part)
    return shape_mesh("box", item.size_m, item.T_world_part)
