"""Multi-scan alignment of the ten Stanford bunny scans: the start poses and
Open3D 0.16's multiway registration (the tutorial's pose graph of pairwise
point-to-plane ICP edges, bun000 fixed), and the scoring of any pose file
against bun.conf. Called by tests/bench/bunny_multiway.sh.

  bunny_multiway.py start DATA OUTDIR      writes OUTDIR/start.txt (bun.conf
      with every scan but bun000 turned 5 deg about a random axis through its
      centroid and moved 5 mm, seeded), OUTDIR/exact.txt (bun.conf) and
      OUTDIR/scans/ (links to the ten scans)
  bunny_multiway.py open3d DATA START OUT VOXEL   Open3D from START, poses to OUT
  bunny_multiway.py score DATA POSES       prints per scan the rotation and
      centroid error against bun.conf, then the worst of each
  bunny_multiway.py fit DATA POSES...      how well each pose file fits the
      overlaps, by Open3D's evaluate_registration at 1 mm: mean inlier RMSE
      and fitness over the pairs that overlap (fitness >= 0.3 at 2 mm under
      bun.conf), on the scans at a 1 mm voxel
"""
import os
import sys
import time

import numpy as np

NAMES = ["bun000", "bun045", "bun090", "bun180", "bun270", "bun315", "top2", "top3", "chin",
         "ear_back"]


def quat_to_matrix(q):  # (x, y, z, w)
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def matrix_to_quat(r):
    w = np.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = np.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2
    y = np.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2
    z = np.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2
    x = np.copysign(x, r[2, 1] - r[1, 2])
    y = np.copysign(y, r[0, 2] - r[2, 0])
    z = np.copysign(z, r[1, 0] - r[0, 1])
    q = np.array([x, y, z, w])
    return q / np.linalg.norm(q)


def bun_conf(data):
    """scan -> common frame (p_common = R(q)^T p + t, the dataset README's reading)."""
    poses = {}
    for line in open(os.path.join(data, "bun.conf")):
        f = line.split()
        if f and f[0] == "bmesh":
            q = np.array(list(map(float, f[5:9])))
            m = np.eye(4)
            m[:3, :3] = quat_to_matrix(q / np.linalg.norm(q)).T
            m[:3, 3] = list(map(float, f[2:5]))
            poses[f[1][:-4]] = m
    return poses


def read_poses(path):
    poses = {}
    for line in open(path):
        f = line.split()
        if len(f) == 8:
            m = np.eye(4)
            m[:3, :3] = quat_to_matrix(np.array(list(map(float, f[4:8]))))
            m[:3, 3] = list(map(float, f[1:4]))
            poses[f[0]] = m
    return poses


def write_poses(path, poses):
    with open(path + ".tmp", "w") as out:
        for n in NAMES:
            m = poses[n]
            q = matrix_to_quat(m[:3, :3])
            out.write(f"{n} {m[0, 3]:.9f} {m[1, 3]:.9f} {m[2, 3]:.9f} "
                      f"{q[0]:.12f} {q[1]:.12f} {q[2]:.12f} {q[3]:.12f}\n")
    os.replace(path + ".tmp", path)


def centroid(data, name):
    import open3d as o3d
    return np.asarray(o3d.io.read_point_cloud(os.path.join(data, name + ".ply")).points).mean(0)


def angle_deg(r):
    return np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)))


def start(data, outdir):
    truth = bun_conf(data)
    rng = np.random.default_rng(2026)
    perturbed = {}
    for n in NAMES:
        m = truth[n].copy()
        if n != "bun000":
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            a = np.radians(5.0)
            k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            rot = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k
            c = m[:3, :3] @ centroid(data, n) + m[:3, 3]  # the centroid in the common frame
            shift = rng.normal(size=3)
            shift *= 0.005 / np.linalg.norm(shift)
            turn = np.eye(4)
            turn[:3, :3] = rot
            turn[:3, 3] = c - rot @ c + shift
            m = turn @ m
        perturbed[n] = m
    os.makedirs(os.path.join(outdir, "scans"), exist_ok=True)
    for n in NAMES:
        link = os.path.join(outdir, "scans", n + ".ply")
        if not os.path.exists(link):
            os.symlink(os.path.abspath(os.path.join(data, n + ".ply")), link)
    write_poses(os.path.join(outdir, "start.txt"), perturbed)
    write_poses(os.path.join(outdir, "exact.txt"), truth)


def open3d_multiway(data, start_path, out_path, voxel):
    import open3d as o3d
    reg = o3d.pipelines.registration
    poses = read_poses(start_path)
    t0 = time.time()
    clouds = []
    for n in NAMES:
        c = o3d.io.read_point_cloud(os.path.join(data, n + ".ply")).voxel_down_sample(voxel)
        c.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=4 * voxel, max_nn=30))
        clouds.append(c)
    dist = 2 * voxel
    graph = reg.PoseGraph()
    for n in NAMES:
        graph.nodes.append(reg.PoseGraphNode(poses[n]))
    edges = 0
    for a in range(len(NAMES)):
        for b in range(a + 1, len(NAMES)):
            init = np.linalg.inv(poses[NAMES[b]]) @ poses[NAMES[a]]  # scan a -> scan b
            r = reg.registration_icp(clouds[a], clouds[b], dist, init,
                                     reg.TransformationEstimationPointToPlane(),
                                     reg.ICPConvergenceCriteria(max_iteration=100))
            if r.fitness < 0.3:  # as percept's loop_min_fitness
                continue
            info = reg.get_information_matrix_from_point_clouds(clouds[a], clouds[b], dist,
                                                                r.transformation)
            graph.edges.append(reg.PoseGraphEdge(a, b, r.transformation, info, uncertain=False))
            edges += 1
    option = reg.GlobalOptimizationOption(max_correspondence_distance=dist,
                                          edge_prune_threshold=0.25, reference_node=0)
    reg.global_optimization(graph, reg.GlobalOptimizationLevenbergMarquardt(),
                            reg.GlobalOptimizationConvergenceCriteria(), option)
    elapsed = time.time() - t0
    write_poses(out_path, {n: graph.nodes[i].pose for i, n in enumerate(NAMES)})
    print(f"open3d: {edges} pair edges, {elapsed:.2f} s")


def score(data, path):
    truth = bun_conf(data)
    poses = read_poses(path)
    worst_deg = worst_mm = 0.0
    for n in NAMES:
        e = np.linalg.inv(truth[n]) @ poses[n]
        c = centroid(data, n)
        mm = 1000 * np.linalg.norm((poses[n][:3, :3] @ c + poses[n][:3, 3]) -
                                   (truth[n][:3, :3] @ c + truth[n][:3, 3]))
        deg = angle_deg(e[:3, :3])
        print(f"  {n:9s} {deg:.3f} deg  centroid {mm:.3f} mm")
        worst_deg, worst_mm = max(worst_deg, deg), max(worst_mm, mm)
    print(f"  worst     {worst_deg:.3f} deg  centroid {worst_mm:.3f} mm")


def fit(data, paths):
    import open3d as o3d
    reg = o3d.pipelines.registration
    clouds = {n: o3d.io.read_point_cloud(os.path.join(data, n + ".ply")).voxel_down_sample(0.001)
              for n in NAMES}
    truth = bun_conf(data)
    pairs = [(a, b) for i, a in enumerate(NAMES) for b in NAMES[i + 1:]
             if reg.evaluate_registration(clouds[a], clouds[b], 0.002,
                                          np.linalg.inv(truth[b]) @ truth[a]).fitness >= 0.3]
    for path in paths:
        poses = truth if path == "bun.conf" else read_poses(path)
        rmse, fitness = [], []
        for a, b in pairs:
            r = reg.evaluate_registration(clouds[a], clouds[b], 0.001,
                                          np.linalg.inv(poses[b]) @ poses[a])
            rmse.append(r.inlier_rmse)
            fitness.append(r.fitness)
        print(f"  fit of {os.path.basename(path)} over {len(pairs)} overlapping pairs at 1 mm: "
              f"mean inlier RMSE {1000 * np.mean(rmse):.4f} mm, mean fitness {np.mean(fitness):.4f}")


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "start":
        start(sys.argv[2], sys.argv[3])
    elif cmd == "open3d":
        open3d_multiway(sys.argv[2], sys.argv[3], sys.argv[4], float(sys.argv[5]))
    elif cmd == "score":
        score(sys.argv[2], sys.argv[3])
    elif cmd == "fit":
        fit(sys.argv[2], sys.argv[3:])
    else:
        sys.exit(f"unknown command {cmd}")
