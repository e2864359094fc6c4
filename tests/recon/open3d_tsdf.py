"""Independent reference for tests/recon/tsdf_test.cpp: fuse the same depth maps with Open3D's
ScalableTSDFVolume (legacy pipeline) and write its marching-cubes mesh.

usage: open3d_tsdf.py DIR VIEWS VOXEL SDF_TRUNC DEPTH_TRUNC
DIR holds depth_<i>.npy (H x W float32, camera z, 0 = none), rgb_<i>.npy (H x W x 3 float32 0..1),
intrinsics.npy (VIEWS x 4: fx fy cx cy in mvgsr's convention, pixel (0, 0) centred at (0.5, 0.5))
and cam_from_world.npy (VIEWS x 4 x 4). Writes o3d_vertices.npy and o3d_faces.npy into DIR.
"""

import sys

import numpy as np
import open3d as o3d


def main():
    d, views = sys.argv[1], int(sys.argv[2])
    voxel, trunc, depth_trunc = map(float, sys.argv[3:6])
    intrinsics = np.load(f"{d}/intrinsics.npy")
    extrinsics = np.load(f"{d}/cam_from_world.npy")
    volume = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=voxel, sdf_trunc=trunc,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8)
    for i in range(views):
        depth = np.ascontiguousarray(np.load(f"{d}/depth_{i}.npy").astype(np.float32))
        rgb = np.ascontiguousarray(
            (np.clip(np.load(f"{d}/rgb_{i}.npy"), 0, 1) * 255).round().astype(np.uint8))
        h, w = depth.shape
        fx, fy, cx, cy = intrinsics[i]
        # Open3D centres pixel (0, 0) at (0, 0).
        K = o3d.camera.PinholeCameraIntrinsic(w, h, fx, fy, cx - 0.5, cy - 0.5)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(rgb), o3d.geometry.Image(depth), depth_scale=1.0,
            depth_trunc=depth_trunc, convert_rgb_to_intensity=False)
        volume.integrate(rgbd, K, extrinsics[i])
    mesh = volume.extract_triangle_mesh()
    np.save(f"{d}/o3d_vertices.npy", np.asarray(mesh.vertices, dtype=np.float64))
    np.save(f"{d}/o3d_faces.npy", np.asarray(mesh.triangles, dtype=np.int32))


if __name__ == "__main__":
    main()
