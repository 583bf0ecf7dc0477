"""Tolerances and defaults of the texrel package, in one place."""

__all__ = [
    "BOP_FRACTIONS",
    "BOP_IMAGE_WIDTH",
    "BOP_MSPD_PIXELS",
    "BOP_VSD_DELTA",
    "CALIBRATION",
    "CALIBRATION_MARGIN",
    "CALIBRATION_WINDOW",
    "CANDIDATE_THRESHOLD",
    "CHART_FIT",
    "CHART_SEARCH",
    "CHECKER_MIN_PATCHES",
    "CHECKER_OCCLUSION",
    "CLUSTER_CORE_POINTS",
    "CLUSTER_EPS",
    "CLUSTER_MIN_POINTS",
    "CLUSTER_STRIDE",
    "CLUTTER_SEGMENTATIONS",
    "CONVEX_FLAT_DEG",
    "CONVEX_MARGIN",
    "CONVEX_SMOOTHING",
    "DISC_ANGLES",
    "DISC_TOL",
    "FOREST_MAX_DEPTH",
    "FOREST_MIN_SPLIT",
    "FOREST_PAPER_DEPTH",
    "FOREST_SUBSAMPLE",
    "FOREST_TREES",
    "GRID_STEP",
    "NORMAL_JUMP",
    "NORMAL_STEP",
    "OPEN_SET_GRID",
    "OPEN_SET_RIGHT_FLAGGED",
    "PART_SEGMENTATION",
    "PCD_INTRINSICS_TOLERANCE",
    "PCD_TABLE_SHARE",
    "PLANE_DISTANCE",
    "PLANE_ITERATIONS",
    "PLANE_SCORE_POINTS",
    "POSE_COLOUR_WEIGHT",
    "POSE_DISTINCT",
    "POSE_EDGE_LENGTH",
    "POSE_FIT_MARGIN",
    "POSE_FPFH_RADIUS",
    "POSE_ICP_ITERATIONS",
    "POSE_INLIER",
    "POSE_MESH_POINTS",
    "POSE_MIN_FIT",
    "POSE_MIN_SCORE",
    "POSE_NORMAL_ANGLE",
    "POSE_NORMAL_NEIGHBOURS",
    "POSE_RANSAC_CONFIDENCE",
    "POSE_RANSAC_ITERATIONS",
    "POSE_RANSAC_SKIP",
    "POSE_RANSAC_VOXEL",
    "POSE_REFERENCES",
    "POSE_REFINE_MARGIN",
    "POSE_REFINE_MOST",
    "POSE_REST_TOLERANCE",
    "POSE_SCORE_POINTS",
    "POSE_TIE",
    "POSE_TOP",
    "POSE_TURN_STEP",
    "POSE_VOXEL",
    "RECALL_FRACTION",
    "RELATION_RANGES",
    "ROTATION_TOL",
    "SEGMENTATION",
    "SEGMENTATIONS",
    "SEGMENT_SHARE",
    "SEGMENT_STRIDE",
    "SGBM_BLOCK_SIZE",
    "SGBM_DISP12_MAX_DIFF",
    "SGBM_MIN_DISPARITY",
    "SGBM_NUM_DISPARITIES",
    "SGBM_SPECKLE_RANGE",
    "SGBM_SPECKLE_WINDOW",
    "SGBM_UNIQUENESS",
    "SIGNATURE",
    "SPLIT_ADJACENT",
    "SPLIT_COLOUR",
    "SPLIT_LIGHTNESS",
    "SPLIT_MIN_VOXELS",
    "SPLIT_SMOOTHING",
    "SPLIT_VOXEL",
    "STATS_BANDS",
    "STATS_CLOSING",
    "STATS_DISTANCE_BINS",
    "STATS_EDGE_JUMP",
    "STATS_EDGE_REACH",
    "STATS_FLYING",
    "STATS_LAGS",
    "STATS_LUMA_BINS",
    "STATS_MIN_TILES",
    "STATS_OBJECT_MARGIN",
    "STATS_TABLE_BAND",
    "STATS_TILE",
    "STATS_TILE_FILL",
    "SYMMETRY_STEP",
    "TABLE_CLEARANCE",
    "TASKS",
    "TEXLET_FLATNESS",
    "TEXLET_MIN_POINTS",
    "TEXLET_RADIUS",
    "TEXLET_STRIDE",
    "THREADS",
    "TOP_PERCENTILE",
    "UNKNOWN_CONFIDENCE",
    "UNKNOWN_DISTANCE",
    "UNKNOWN_HEIGHT",
    "UNKNOWN_SUPPORT",
]

ROTATION_TOL = 1e-6  # |RᵀR − I| and bottom-row tolerance of a rigid transform
GRID_STEP = 0.002  # metres between workspace grid samples on the table
DISC_ANGLES = 1440  # samples per circle when searching the largest workspace disc
DISC_TOL = 1e-5  # metres, bisection tolerance of the workspace disc radius

# Stereo (OpenCV StereoSGBM on a rectified pair)
SGBM_MIN_DISPARITY = 32  # f = 580 px, b = 0.12 m: depth <= 2.2 m (the far table edge)
SGBM_NUM_DISPARITIES = 80  # multiple of 16: depth >= 0.62 m (the nearest object tops)
SGBM_BLOCK_SIZE = 5
SGBM_UNIQUENESS = 10  # percent margin of the best match over the second
SGBM_SPECKLE_WINDOW = 100  # px; smaller blobs of consistent disparity are dropped
SGBM_SPECKLE_RANGE = 2  # disparity levels within a speckle blob
SGBM_DISP12_MAX_DIFF = 1  # px, left-right consistency

# Colour calibration (§III-C)
CALIBRATION = "linear"  # validated; texrel.colour.CALIBRATIONS: "paper" (eqs. 1, 2) or "linear"
CALIBRATION_MARGIN = 10.0  # m of eq. (1): normalised values span [m, 255 - m]
CALIBRATION_WINDOW = 0.5  # half-width of the averaged window, in projected half-patches
CHART_SEARCH = 10  # px, largest shift per axis at which the checker is looked for
CHART_FIT = 0.85  # half-width of the windows that locate it, in projected half-patches
# m: a patch whose depth window reads this much nearer than the patch is hidden
# (an object stands in front of the chart); depth at the chart's edges and dark
# patches can be 37 mm off on a chart nothing hides (README, Recognition)
CHECKER_OCCLUSION = 0.05
CHECKER_MIN_PATCHES = 12  # a view seeing fewer of the 24 patches goes uncalibrated

# Relations (§III-E) and their histogram ranges (§IV-C: distance 0-300 mm, angle 0-180 deg)
RELATION_RANGES = {
    "angle": (0.0, 180.0),  # degrees between normals
    "distance": (0.0, 300.0),  # mm
    "normal_distance": (-300.0, 300.0),  # mm, inward positive
    "L": (0.0, 100.0),  # CIELAB lightness
    "a": (-128.0, 128.0),
    "b": (-128.0, 128.0),
    "H": (0.0, 360.0),  # HSV hue, degrees
    "S": (0.0, 1.0),
    "V": (0.0, 1.0),
}

# Signature (§III-E, F), forest depth and calibration method depart from the paper;
# `texrel experiment validate` chose them on a set of another seed (README, Experiments)
SIGNATURE = "texrel"  # the default preset of texrel.features.PRESETS

# Random Forest (§III-H)
FOREST_TREES = 100  # M
FOREST_SUBSAMPLE = 0.5  # gamma: each tree sees half the training set, without replacement
FOREST_MAX_DEPTH = 30  # validated; the paper's is 10
FOREST_PAPER_DEPTH = 10  # the paper's depth, measured next to the default
FOREST_MIN_SPLIT = 5  # nodes with fewer samples are leaves
CANDIDATE_THRESHOLD = 0.25  # vote share of a recognition candidate (§IV-F, §V: unknown below)
# Open-set rejection beyond the paper's threshold: a cluster is flagged unknown
# below this vote share or farther than this L1 distance (default signature)
# from every training signature of the object it is recognised as ...
UNKNOWN_CONFIDENCE = 0.3
UNKNOWN_DISTANCE = 2.0
# ... or, standing on the table (lowest points within UNKNOWN_SUPPORT of it),
# its top is farther than UNKNOWN_HEIGHT from every top of the recognised
# object's training samples (tops: the TOP_PERCENTILE of the points' heights);
# the three values were chosen on tables of another seed than any reported
# (README, Pose under clutter). `texrel experiment open-set` on the
# calibrated cell (2026-12-24, commit ff3258b; dev seed 7, test seed 11)
# chose 0.4, 2.5 and 0.004 by OPEN_SET_RIGHT_FLAGGED: 85.7 % of the test
# distractors and 3.2 % of the right answers flagged, against 86.4 and 4.0 %
# for these; not adopted until the pose figures are measured with them
UNKNOWN_HEIGHT = 0.008  # m
UNKNOWN_SUPPORT = 0.016  # m, twice the table clearance
TOP_PERCENTILE = 98.0
# `texrel experiment open-set`: the grid its dev tables are searched over
# (vote share, novelty, height error in m or None for no height check) and
# its criterion: the values flagging the most distractors while flagging at
# most this share of the trained objects recognised right
OPEN_SET_GRID = (
    (0.3, 0.4, 0.5, 0.6, 0.7),
    (0.75, 1.0, 1.5, 2.0, 2.5, 3.0),
    (0.004, 0.006, 0.008, 0.010, 0.015, None),
)
OPEN_SET_RIGHT_FLAGGED = 0.02

# Segmentation (§III-A)
SEGMENT_STRIDE = 16  # the table plane is fitted to every 16th point of the fused cloud
# segmentation scores: a cluster counts for an instance (merged, split) from a fifth of it
SEGMENT_SHARE = 0.2
PLANE_DISTANCE = 0.005  # m, RANSAC inlier distance of the table plane
PLANE_ITERATIONS = 500
PLANE_SCORE_POINTS = 4000  # points each plane hypothesis is scored on
TABLE_CLEARANCE = 0.008  # m above the plane where objects begin (Kinect noise is ~2 mm here)
CLUSTER_EPS = 0.01  # m, DBSCAN neighbourhood
CLUSTER_MIN_POINTS = 200  # smaller clusters are noise
CLUSTER_STRIDE = 4  # DBSCAN runs on every 4th point (an object has hundreds within eps)
CLUSTER_CORE_POINTS = 3  # neighbours within eps of a DBSCAN core point, among those
# Segmentation methods: the paper's Euclidean clustering, or its clusters split
# into regions of one colour (texrel.cluster_split.split_labels); the split's
# settings were chosen on tables of another seed than any reported (README)
SEGMENTATIONS = ("euclidean", "regions", "convex")
SEGMENTATION = "euclidean"  # the paper's: recognition and pose keep an object in one cluster
PART_SEGMENTATION = "convex"  # texrel segment's: parts, as a segmentation benchmark labels them
CLUTTER_SEGMENTATIONS = ("euclidean", "regions")  # experiment robustness's default methods
SPLIT_VOXEL = 0.004  # m, the region graph's nodes are voxels of this size
SPLIT_ADJACENT = 0.0065  # m, voxels closer than this are neighbours (just over 1.5 voxels)
SPLIT_SMOOTHING = 2  # voxel colours are averaged with their neighbours' this many times
SPLIT_COLOUR = 12.0  # CIELAB difference (L weighted by SPLIT_LIGHTNESS) below which regions merge
SPLIT_LIGHTNESS = 0.5
SPLIT_MIN_VOXELS = 40  # smaller regions join the neighbour they share most edges with
# Convex segmentation (after LCCP, Stein et al. 2014): pixel normals from the
# organised cloud over NORMAL_STEP px (none across a depth edge), averaged per
# voxel and CONVEX_SMOOTHING times with the voxel's neighbours; voxels whose
# normals lie within CONVEX_FLAT_DEG of their neighbours' form patches, and
# patches join where the mean convexity of their boundary,
# (n1 - n2) . (x1 - x2) / |x1 - x2|, is at least CONVEX_MARGIN. Chosen on the
# 45 learn scenes of the Object Segmentation Database (most parts whole, then
# fewest merged and split clusters, over flat 3-25 deg, smoothing 0-4,
# margin -0.3-0.04): 138 of 147 parts whole, 3 clusters merged, 2 parts split
NORMAL_STEP = 3
NORMAL_JUMP = 4.0  # x the point spacing on a surface facing the camera: a depth edge
CONVEX_SMOOTHING = 4
CONVEX_FLAT_DEG = 5.0
CONVEX_MARGIN = 0.04

# Texlets (§III-D)
TEXLET_STRIDE = 3  # px between sampled image positions
TEXLET_RADIUS = 4  # px: a texlet fits a plane to a (2r + 1)^2 window (~15 mm at 1 m)
TEXLET_MIN_POINTS = 12  # valid object points a window needs
TEXLET_FLATNESS = (
    0.3  # max smallest/largest eigenvalue ratio: Kinect noise is ~2 mm on a 15 mm patch
)

# Pose estimation (§V) and its evaluation (bop_toolkit's pose_error.py)
POSE_INLIER = 0.005  # m, RANSAC inlier distance and the score's "within" distance
POSE_VOXEL = 0.004  # m, object clouds keep one point per voxel
POSE_NORMAL_NEIGHBOURS = 16  # points a cloud's normal is fitted to
POSE_RANSAC_VOXEL = 0.006  # m, clouds are thinned further for FPFH matching and the first ICP round
POSE_FPFH_RADIUS = 0.03  # m, FPFH neighbourhood
POSE_COLOUR_WEIGHT = 1.0  # weight of CIELAB (L in 0-100) next to the FPFH bins (thirds sum to 100)
POSE_RANSAC_ITERATIONS = 5000
POSE_RANSAC_CONFIDENCE = 0.999
# RANSAC runs only when no resting turn fits this share of the scored cluster
# points (chosen on dev tables, seed 7: as many correct poses, RANSAC for 4 objects in 10)
POSE_RANSAC_SKIP = 0.7
POSE_EDGE_LENGTH = 0.9  # pre-rejection: edge lengths of the two triangles agree to 10 %
POSE_NORMAL_ANGLE = 30.0  # degrees, pre-rejection: matched normals agree after the turn
POSE_REST_TOLERANCE = 10.0  # degrees between up directions of two distinct resting orientations
POSE_TURN_STEP = 15.0  # degrees between turns about the vertical of a resting hypothesis
POSE_SCORE_POINTS = 200  # cluster points a hypothesis is scored on
POSE_TOP = 3  # best-scored distinct hypotheses refined by ICP
POSE_DISTINCT = 20.0  # degrees between two refined hypotheses
POSE_FIT_MARGIN = 0.15  # refined hypotheses fit at most this much worse than the best
POSE_TIE = 0.02  # refined fits this close to the best are told apart by colour
POSE_ICP_ITERATIONS = 15  # per ICP round (10 mm on the thinned cluster, then 5 mm on all of it)
# after the first ICP round, hypotheses (of both training samples) fitting the
# thinned cluster within this of the best take the second, at most POSE_REFINE_MOST
# of them (None: every hypothesis takes both rounds, the search before 2026-12-24);
# chosen on dev tables of seed 7 (benchmarks/pose_choice.py): as many right poses
# as every hypothesis refined, 2.6 fine rounds a cluster against 5.0
POSE_REFINE_MARGIN = 0.05
POSE_REFINE_MOST = 3
POSE_MIN_FIT = 0.9  # a mesh pose fitting fewer cluster points within POSE_INLIER is unverified
POSE_MIN_SCORE = 0.7  # a training-sample pose matching fewer of its points is unverified
POSE_REFERENCES = 2  # nearest training samples aligned with source "training"
POSE_MESH_POINTS = 20_000  # surface samples of a mesh model before thinning
RECALL_FRACTION = 0.1  # an ADD(-S) below this fraction of the diameter is a correct pose
# BOP 2019+ scores (bop_toolkit's scripts/eval_bop19_pose.py)
BOP_FRACTIONS = tuple(round(0.05 * k, 2) for k in range(1, 11))  # VSD τ and thresholds; MSSD
BOP_VSD_DELTA = 15.0  # mm, VSD's visibility tolerance
BOP_MSPD_PIXELS = tuple(5.0 * k for k in range(1, 11))  # MSPD thresholds for a 640 px image
BOP_IMAGE_WIDTH = 640  # px, the width the MSPD thresholds are given for
SYMMETRY_STEP = 0.01  # bop_toolkit's max_sym_disc_step for continuous symmetries
# Library threads of a texrel process (numba, OpenMP, BLAS, Open3D's TBB;
# texrel.workers.limit_threads): one, measured faster than two on 2 cores
THREADS = 1
# Tasks of one job run at once, each on one library thread (texrel.workers.
# run_chains: a capture's cameras); None: the CPUs of the process. A pool's
# workers run one each.
TASKS = None

# Organised clouds (texrel.pcd): an organised pinhole cloud's points fall on
# their pixels within this (px, 99th percentile); its table plane holds at
# least this share of the points with depth
PCD_INTRINSICS_TOLERANCE = 0.5
PCD_TABLE_SHARE = 0.2

# Sensor statistics (texrel.harness.sensor_stats): sRGB luma bins of object pixels,
# distance bins of table tiles (m, 0.1 m wide over the Object Segmentation
# Database's range, 0.6-1.5 m; a bin is judged where both sides have
# STATS_MIN_TILES tiles in it), the closing that fills a region's holes (px, the Kinect's
# correlation window), tiles (px) and the share of a tile that must be table,
# the table's band about its plane (m) and its margin from objects (px), a
# depth step between surfaces (m), how far either side of it a pixel's
# neighbours are taken (px) and how far from both a flying pixel lies (m),
# the autocorrelation lags (px), and the bands a simulated figure must stay
# within: valid shares and autocorrelations absolute, sigma and step relative
STATS_LUMA_BINS = ((0, 40), (40, 80), (80, 140), (140, 256))
STATS_DISTANCE_BINS = tuple((round(0.6 + 0.1 * k, 1), round(0.7 + 0.1 * k, 1)) for k in range(9))
STATS_CLOSING = 9
STATS_TILE, STATS_TILE_FILL, STATS_MIN_TILES = 60, 0.95, 5
STATS_TABLE_BAND, STATS_OBJECT_MARGIN = 0.01, 10
STATS_EDGE_JUMP, STATS_EDGE_REACH, STATS_FLYING = 0.02, 2, 0.01
STATS_LAGS = (1, 2, 4, 8)
STATS_BANDS = {"valid": 0.05, "sigma": 0.2, "acf": 0.08, "step": 0.15}

# Cue ceilings (texrel.harness.cues): objects of one model colour count as one colour
# under a preset where the camera saw them within this CIEDE2000 (the median
# over up to SEEN_SAMPLES samples each); 5 is the separation the set's
# metamer pairs are made to exceed under the light they are not matched for
SEEN_ALIKE_DE00 = 5.0
SEEN_SAMPLES = 5
