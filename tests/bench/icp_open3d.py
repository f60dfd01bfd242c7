"""Open3D's side of tests/bench/icp_vs_open3d_pcl.sh.

    /usr/bin/python3 icp_open3d.py OUT_DIR DISTANCE ITERATIONS

Reads OUT_DIR/starts.txt and the scans with normals (OUT_DIR/<scan>.ply) that
icp_bench wrote, runs registration_icp (point-to-plane) from every start in
the two modes of icp_bench (converged: ICPConvergenceCriteria(1e-6, 1e-6,
ITERATIONS); fixed: relative_fitness = relative_rmse = 0, so exactly
ITERATIONS iterations) and prints icp_bench's line format. Only the
registration_icp call is timed; one untimed warm-up run first. Fitness and
inlier RMSE are Open3D's own (the same definitions as percept's).
"""
import sys
import time

import numpy as np
import open3d as o3d


def rotation_error_deg(a, b):
    r = a[:3, :3] @ b[:3, :3].T
    s = np.linalg.norm([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return np.degrees(np.arctan2(s, np.trace(r) - 1))


def translation_error(a, b):
    return np.linalg.norm(a[:3, 3] - a[:3, :3] @ (b[:3, :3].T @ b[:3, 3]))


def main():
    out, distance, iterations = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
    runs = []
    for line in open(out + "/starts.txt"):
        f = line.split()
        runs.append((f[0], f[1], int(f[2]), np.array(f[3:19], float).reshape(4, 4),
                     np.array(f[19:35], float).reshape(4, 4)))
    clouds = {}
    for s, t, *_ in runs:
        for name in (s, t):
            if name not in clouds:
                clouds[name] = o3d.io.read_point_cloud(out + "/" + name + ".ply")
                assert clouds[name].has_normals(), name
    reg = o3d.pipelines.registration
    method = reg.TransformationEstimationPointToPlane()
    criteria = {
        "converged": reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6,
                                                max_iteration=iterations),
        "fixed": reg.ICPConvergenceCriteria(relative_fitness=0.0, relative_rmse=0.0,
                                            max_iteration=iterations),
    }
    s, t, _, gt, _ = runs[0]
    reg.registration_icp(clouds[s], clouds[t], distance, gt, method, criteria["converged"])
    for s, t, seed, gt, start in runs:
        for mode in ("converged", "fixed"):
            t0 = time.perf_counter()
            r = reg.registration_icp(clouds[s], clouds[t], distance, start, method, criteria[mode])
            ms = 1e3 * (time.perf_counter() - t0)
            m = np.asarray(r.transformation)
            print("tool=open3d mode=%s pair=%s:%s seed=%d time_ms=%.2f rot_err_deg=%.5f "
                  "trans_err_mm=%.4f iterations=-1 fitness=%.5f rmse_mm=%.4f" %
                  (mode, s, t, seed, ms, rotation_error_deg(m, gt), 1e3 * translation_error(m, gt),
                   r.fitness, 1e3 * r.inlier_rmse), flush=True)


if __name__ == "__main__":
    main()
