"""Open3D's side of tests/bench/global_vs_open3d.sh.

    /usr/bin/python3 global_open3d.py SRC REF GT_4x4 VOXEL POSES

For every line "seed p00 ... p33" of POSES (written by
global_registration_bench), moves SRC by that pose P and registers it onto
REF the way Open3D's global-registration tutorial does, with percept's
defaults: voxel_down_sample(VOXEL), normals within 2 VOXEL (max 30),
FPFH within 5 VOXEL (max 100), registration_ransac_based_on_feature_matching
(mutual filter, 1.5 VOXEL, point-to-point, 3 points, edge-length 0.9 and
distance checkers, RANSACConvergenceCriteria(100000, 0.999)). The timed part
is everything after reading the files (downsampling included), as for
percept. Prints global_registration_bench's line format, errors against
GT * P^-1.
"""
import sys
import time

import numpy as np
import open3d as o3d

reg = o3d.pipelines.registration


def rotation_error_deg(a, b):
    r = a[:3, :3] @ b[:3, :3].T
    return np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)))


def translation_error(a, b):
    # Translation of a * b^-1, as percept's TranslationError.
    return np.linalg.norm(a[:3, 3] - a[:3, :3] @ (b[:3, :3].T @ b[:3, 3]))


def main():
    src_path, ref_path, gt_path, voxel, poses_path = sys.argv[1:6]
    voxel = float(voxel)
    src = o3d.io.read_point_cloud(src_path)
    ref = o3d.io.read_point_cloud(ref_path)
    gt = np.loadtxt(gt_path, comments="#").reshape(4, 4)
    for line in open(poses_path):
        fields = line.split()
        if not fields:
            continue
        seed = int(fields[0])
        pose = np.array([float(v) for v in fields[1:17]]).reshape(4, 4)
        if hasattr(o3d.utility, "random"):
            o3d.utility.random.seed(seed)
        moved = o3d.geometry.PointCloud(src)
        moved.transform(pose)
        truth = gt @ np.linalg.inv(pose)
        start = time.perf_counter()
        down = []
        for cloud in (moved, ref):
            d = cloud.voxel_down_sample(voxel)
            d.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
            f = reg.compute_fpfh_feature(
                d, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
            down.append((d, f))
        distance = 1.5 * voxel
        result = reg.registration_ransac_based_on_feature_matching(
            down[0][0], down[1][0], down[0][1], down[1][1], True, distance,
            reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
             reg.CorrespondenceCheckerBasedOnDistance(distance)],
            reg.RANSACConvergenceCriteria(100000, 0.999))
        elapsed = time.perf_counter() - start
        t = np.asarray(result.transformation)
        print("open3d seed=%d time_s=%.4f rot_err_deg=%.4f trans_err_m=%.5f fitness=%.4f "
              "success=%d trials=-" % (seed, elapsed, rotation_error_deg(t, truth),
                                       translation_error(t, truth), result.fitness,
                                       1 if result.fitness >= 0.1 else 0))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
