# PCL 1.13: kd-trees, filters, GICP, segmentation building blocks. PCL headers
# stay inside the src/ of the module that uses them. Debian: libpcl-dev
# find_package(PCL) loads VTK's config, which needs the MPI C target: the
# project therefore enables C as well as CXX.
find_package(PCL 1.13 QUIET COMPONENTS common kdtree search io filters features keypoints
             registration segmentation sample_consensus)
percept_require(PCL 1.13 libpcl-dev "${PCL_FOUND}" "${PCL_VERSION}")
