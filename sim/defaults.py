"""Tolerances and defaults of the sim package, in one place."""

__all__ = [
    "ANGULAR_DAMPING",
    "ANGULAR_REST",
    "AXIAL_NOISE",
    "BLACKBODY_RANGE",
    "BOARD_ALBEDO",
    "BOX_MARGIN",
    "CALIBRATION_INK",
    "CALIBRATION_PAPER",
    "CHECKER_SAMPLES",
    "CHECKER_SPECTRA",
    "COLLISION_MARGIN",
    "COLOUR_CAMERA",
    "CONTACT_EDGE",
    "CONTACT_GAP",
    "CONTACT_STEPS",
    "CONTACT_TOLERANCE",
    "CORRELATION_WINDOW",
    "CORRUPT_DISPARITY_STD",
    "DAYLIGHT_RANGE",
    "DENSITY",
    "DEPTH_NOISE_WINDOWS",
    "DEPTH_OUTPUT_STEP",
    "DISPARITY_STEP",
    "DISTORTION_GRID",
    "DROP_HEIGHT",
    "EDGE_SPLIT",
    "FIELD_COVER",
    "FIELD_ROUNDS",
    "FIELD_SMOOTHING",
    "FIELD_STEP",
    "FIXTURE_SECTIONS",
    "FIXTURE_SHININESS",
    "FIXTURE_SPECULAR",
    "FRICTION",
    "GEAR_TOOTH_FRACTION",
    "GRAVITY",
    "GRAZING_LIMIT",
    "INTERFERENCE_BLOB",
    "IR_DETECTION",
    "IR_DOT",
    "IR_FOCAL",
    "IR_GAIN",
    "IR_NOISE",
    "IR_REFLECTANCE",
    "IR_SATURATION",
    "IR_SPECKLE",
    "LINEAR_REST",
    "LLVM_LIBRARY",
    "LUMA",
    "MAX_DIMENSION_MM",
    "MAX_HULL_VERTICES",
    "MAX_SETTLE_TIME",
    "METAMER_BOUNDS",
    "METAMER_TERMS",
    "MIN_DIMENSION_MM",
    "MIN_SETTLE_TIME",
    "MISREGISTRATION_FRAMES",
    "MISREGISTRATION_WINDOW",
    "MITSUBA_DEPTH_EDGE",
    "MITSUBA_FAR",
    "MITSUBA_MAX_DEPTH",
    "MITSUBA_NEAR",
    "MITSUBA_SPP",
    "MITSUBA_STEP_RAMP",
    "OBJECT_SHININESS",
    "OBJECT_SPECULAR",
    "OCCLUDED_VISIBLE",
    "OCCLUDING_GAP",
    "OCCLUDING_SPREAD",
    "PATCH_LIFT",
    "PILE_ATTEMPTS",
    "PILE_CONTACT",
    "PILE_LIFT",
    "PILE_SAMPLES",
    "PILE_SPREAD",
    "PLACEMENT_ATTEMPTS",
    "PREVIEW_WIDTH",
    "PYBULLET_DIFFUSE",
    "PYBULLET_FAR",
    "PYBULLET_NEAR",
    "PYBULLET_SPECULAR",
    "RANDOMISE",
    "RAW_BITS",
    "RECYCLE_AFTER",
    "REST_STEPS",
    "ROLLING_FRICTION",
    "ROUND_SECTIONS",
    "SETTLE_ATTEMPTS",
    "SHADOW_OFFSET",
    "SPECTRAL_RANGE",
    "SPHERE_SUBDIVISIONS",
    "SRGB_LUT_SIZE",
    "SYMMETRY_ANGLES",
    "SYMMETRY_SAMPLES",
    "SYMMETRY_TOL_MM",
    "TABLE_ATTEMPTS",
    "TABLE_GAP",
    "TABLE_SHININESS",
    "TABLE_SPECULAR",
    "TABLE_TEXEL",
    "TABLE_THICKNESS",
    "TEXTURE_EDGE_MM",
    "TIME_STEP",
    "VIBRATION_CONTRAST",
    "WARP_JUMP",
]

# Object meshes (millimetres)
ROUND_SECTIONS = 64  # facets around cylinders, cones, tubes, tori
SPHERE_SUBDIVISIONS = 3  # icosphere level (642 vertices)
MIN_DIMENSION_MM = 1.0  # smallest extent an object may have
MAX_DIMENSION_MM = 300.0  # largest extent: the distance relation spans 0-300 mm (§IV-C)
SYMMETRY_TOL_MM = 1.0  # a declared symmetry must map the surface onto itself within this

# Physics placement (SI units)
TIME_STEP = 1.0 / 240.0  # s
DENSITY = 700.0  # kg/m³, plastic and wood parts
FRICTION = 0.6  # lateral friction of objects and table
ROLLING_FRICTION = 1e-3  # lets balls and cylinders come to rest (m)
ANGULAR_DAMPING = 0.04  # Bullet's default; linear damping is 0 so free fall is exact
COLLISION_MARGIN = 2e-4  # m; Bullet's default leaves convex hulls hovering ~1 mm
DROP_HEIGHT = 0.005  # m between the lowest point and the table when released
LINEAR_REST = 0.005  # m/s: at rest below this speed ...
ANGULAR_REST = 0.05  # rad/s: ... and this angular speed ...
REST_STEPS = 10  # ... for this many consecutive steps
MIN_SETTLE_TIME = 0.1  # s simulated before rest is tested
MAX_SETTLE_TIME = 4.0  # s simulated at most
MAX_HULL_VERTICES = 256  # collision hull vertices kept per object
PLACEMENT_ATTEMPTS = 200  # spots tried per object of a table before starting over
TABLE_ATTEMPTS = 20  # fresh arrangements tried before a table is declared impossible
TABLE_GAP = 0.02  # m, least gap between the footprints of two objects on a table
# touching tables: surfaces subdivided to 1 mm edges, slid to within 0.2 mm (+ 1 mm
# of measuring error), 0.05 mm tolerance, at most 60 sphere-tracing steps
CONTACT_EDGE, CONTACT_GAP, CONTACT_TOLERANCE, CONTACT_STEPS = 1e-3, 2e-4, 5e-5, 60
# occluding tables: the hidden object keeps less than 70 % of its silhouette (BOP's
# visib_fract) from one Kinect; its footprint stays 3 mm from the occluder's; it
# comes from within 20 degrees of straight behind
OCCLUDED_VISIBLE, OCCLUDING_GAP, OCCLUDING_SPREAD = 0.7, 3e-3, 20.0
# pile tables: each object dropped over a point within 0.2 of the smaller extent of
# it and the one dropped before from that one's centre; a pile has an object whose
# lowest point is over 2 mm up, and each such object lies within 2 mm of another's
# surface (it rests on it), measured from 4000 points drawn on each surface besides
# its vertices; 40 piles are dropped before giving up
PILE_SPREAD, PILE_LIFT, PILE_CONTACT, PILE_SAMPLES = 0.2, 2e-3, 2e-3, 4000
PILE_ATTEMPTS = 40

# Rendering
TABLE_THICKNESS = 0.03  # m, the table top is the plane z = 0
BOARD_ALBEDO = 0.02  # linear reflectance of the checker's black board
PATCH_LIFT = 3e-4  # m, patches sit this far above the board's face
CALIBRATION_PAPER = 0.80  # linear albedo of the calibration board's white paper (a guess)
CALIBRATION_INK = (
    0.04  # linear albedo of its laser-printed squares (a guess; toner is carbon black)
)
OBJECT_SPECULAR, OBJECT_SHININESS = 0.04, 40.0  # Blinn-Phong: painted plastic and wood
TABLE_SPECULAR, TABLE_SHININESS = 0.0, 1.0  # matte laminate
TABLE_TEXEL = 1e-3  # m, texel of the table finish's bitmap in Mitsuba (about a pixel at 1 m)
FIXTURE_SPECULAR, FIXTURE_SHININESS = 0.1, 20.0  # powder-coated robot links, anodised profile
FIXTURE_SECTIONS = 24  # facets around a cylindrical fixture
SHADOW_OFFSET = 1e-4  # m along the normal where shadow rays start
BOX_MARGIN = 1e-5  # m, the raycast culling boxes reach beyond their part (< SHADOW_OFFSET)
PYBULLET_NEAR, PYBULLET_FAR = 0.05, 10.0  # m, TinyRenderer clip planes
LLVM_LIBRARY = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"  # Mitsuba's llvm variants need LLVM 19
MITSUBA_SPP = 16  # samples per pixel of Mitsuba's colour pass
MITSUBA_MAX_DEPTH = 4  # path length of Mitsuba's path tracer
PREVIEW_WIDTH = 320  # px per tile of the contact sheet

# Sensor models
DISPARITY_STEP = 1.0 / 8.0  # px, the Kinect's disparity quantisation
DEPTH_OUTPUT_STEP = 1e-3  # m: the Kinect delivers whole millimetres
# rad (75 deg): steeper surfaces return no structured-light depth. A guess (no
# published figure found); the real captures do not contradict it: on the OSD
# learn split 0.8 % of object pixels with depth have an incidence above 75 deg
# as their noisy depth estimates it (2-px differences; the matching scene 0.6 %).
GRAZING_LIMIT = 1.309
# Axial deviation of Kinect depth over z² (m⁻¹): on the 45 learn scenes of the
# modified Object Segmentation Database (`texrel sensor-stats`, 1279 table
# tiles of 60x60 px at 0.6-1.5 m) the plane residual's σ over z² is 2.2e-3 at
# 0.6-0.7 m, 2.1e-3 at 0.9-1.0 m, 1.9e-3 at 1.4-1.5 m (least squares over all
# tiles 2.07e-3): a constant disparity error, as structured light predicts.
# Nguyen et al. 2012's fit (1.2 + 1.9 (z - 0.4)^2 mm) lies 40 % above it at
# 0.65 m and 25 % below at 1.45 m. The far tiles see the table at up to 70
# deg, the near ones at about 45: the ratio does not grow with the angle.
AXIAL_NOISE = 2.1e-3
CORRELATION_WINDOW = 9  # px, side of the Kinect's correlation window (BlenSor, Landau)
# The depth noise's spatial correlation, matched to the real captures: the
# table residual's autocorrelation along rows in the OSD learn split is 0.73,
# 0.61, 0.42, 0.12 at lags 1, 2, 4, 8 px at every distance (texrel
# sensor-stats), a longer tail than one 9-px box gives (zero at 9 px). Two
# box means (side px, share of the variance) whose sum has that shape.
DEPTH_NOISE_WINDOWS = ((6, 0.53), (14, 0.47))
EDGE_SPLIT = 1.0  # px: a window whose disparities split further apart sees two surfaces (a guess)
IR_GAIN = 5.90e8  # 10-bit IR units per dot at r = 1 mm, cos = 1, albedo 1 (Landau 2016)
IR_SPECKLE = (4.54, 0.196)  # Gamma shape and scale of the dots' speckle (Landau 2016)
IR_NOISE = (-0.126, 10.4)  # mean and std of the IR detector noise (Landau 2016)
IR_DOT = 3  # px, side of a dot's image in the IR camera (a guess)
# px, the IR camera's focal length: disparity and its 1/8 px steps are in its
# pixels, whatever the colour camera's (Smisek, Jancosek, Pajdla 2011: 585.6 px
# IR, 523 px colour; DESIGN: f ≈ 580 px)
IR_FOCAL = 580.0
# Near-infrared reflectance at the projector's 830 nm per material class (an
# object's, fixture's or the table's `material`; `ir_reflectance` overrides).
# It is not the visible colour: most dyes and organic or inorganic colour
# pigments are nearly transparent or strongly reflecting beyond 750 nm
# (Levinson, Berdahl, Akbari 2005, "Solar spectral optical properties of
# pigments", Sol. Energy Mater. Sol. Cells 89: coloured pigments 0.4-0.9 in
# the near infrared), so a dark-dyed plastic returns the pattern, while
# carbon black absorbs across the near infrared (the reason black plastics
# defeat NIR sorting; USGS Spectral Library v7, Kokaly et al. 2017, black
# rubber and black plastic spectra below 0.05 at 830 nm). The values are
# read off those published curves to about 0.1, the class's middle; laminate
# and metal are guesses inside the range of their pigmented coatings.
IR_REFLECTANCE = {
    "plastic": 0.60,  # dyed or pigmented plastic without carbon black (Levinson 2005)
    "paper": 0.70,  # card and printed carton; inks other than carbon black are NIR-clear (USGS v7)
    "wood": 0.55,  # dry wood (USGS v7)
    "laminate": 0.65,  # a light melamine table top (guess: TiO2-pigmented coating)
    "painted": 0.50,  # powder-coated or anodised metal (guess: pigmented coating)
    "carbon_black": 0.05,  # carbon-black plastic (USGS v7, Levinson 2005)
    "rubber": 0.04,  # black rubber (USGS v7)
}
IR_DETECTION = 3 * 10.4  # a dot is found when its mean is three pixel-noise deviations up (a guess)
IR_SATURATION = 1023.0  # the IR camera's 10-bit ceiling: a saturated dot cannot be located
WARP_JUMP = 0.02  # relative depth step between neighbours that ends a surface in a warp (a guess)
INTERFERENCE_BLOB = 2.0  # px, correlation length of interference holes (a guess)
CORRUPT_DISPARITY_STD = 2.0  # px, disparity error where another pattern corrupts a match (a guess)
# A vibrating unit smears the other units' dots across its exposure while its
# own stay sharp (Maimone & Fuchs 2012); interference grows in proportion to
# the others' dot contrast, so the contrast left is the error left: with three
# units they measured the interference error cut by 82 %.
VIBRATION_CONTRAST = 0.18
LUMA = (0.2126, 0.7152, 0.0722)  # Rec. 709 / sRGB luminance weights
RAW_BITS = 12  # ADC depth of the colour cameras' raw samples
SPECTRAL_RANGE = (400.0, 700.0, 5.0)  # nm: first, last, step (5 nm resolves fluorescent lines)
BLACKBODY_RANGE = (1000.0, 40000.0)  # K, temperatures a blackbody light may have
DAYLIGHT_RANGE = (4000.0, 25000.0)  # K, where the CIE daylight series is defined
METAMER_BOUNDS = (0.02, 0.95)  # reflectance limits of a metameric twin
METAMER_TERMS = 12  # cosines in the smooth basis of a metameric black
COLOUR_CAMERA = "Nikon 5100 (NPL)"  # a head's cameras unless its section names others
SRGB_LUT_SIZE = 16384  # entries of the linear -> sRGB8 table of the camera response
MISREGISTRATION_WINDOW = 9  # px: a Kinect's measured depth at a point is the median of this square
# captures of the empty cell whose per-pixel median it is read on (a choice
# of the check, not a sensor fact)
MISREGISTRATION_FRAMES = 8
DISTORTION_GRID = (3, 4)  # cells (rows, columns) of a Kinect's disparity-distortion field (a guess)
# The calibration's estimate of that field from its board pixels (a choice of
# the procedure, not a sensor fact): averaged under a Gaussian of this sigma,
# where the boards' pixels weigh at least this share of the best-covered
# place's; fitted in turn with the depth's gain and bias; kept every step px.
FIELD_SMOOTHING = 24.0  # px
FIELD_COVER = 0.05
FIELD_ROUNDS = 3
FIELD_STEP = 8  # px

# Checks and shapes
CHECKER_SPECTRA = "ColorChecker N Ohta"  # measured patch reflectances (colour-science)
CHECKER_SAMPLES = 24  # board samples per side when testing its overlap with the workspace
SYMMETRY_SAMPLES = 500  # mesh vertices checked against a declared symmetry
SYMMETRY_ANGLES = (0.9, 2.1, 3.14159)  # rad, turns tried about a continuous symmetry axis
GEAR_TOOTH_FRACTION = 0.45  # share of a gear's tooth period spent on the tip
MITSUBA_NEAR, MITSUBA_FAR = 1e-3, 100.0  # m, Mitsuba's clip planes
MITSUBA_DEPTH_EDGE = 0.005  # m: resampled depth interpolates only where its samples are this close
MITSUBA_STEP_RAMP = 0.01  # nm, ramp between two bins of a step spectrum given to Mitsuba
PYBULLET_DIFFUSE, PYBULLET_SPECULAR = 0.8, 0.1  # TinyRenderer's light coefficients
GRAVITY = 9.81  # m/s²
SETTLE_ATTEMPTS = 5  # drops tried before an object that never rests is an error
TEXTURE_EDGE_MM = 4.0  # longest edge of a printed object's exported model

# Generation workers
RECYCLE_AFTER = 100  # samples a worker process makes before a fresh one replaces it

# Randomised conditions (``--randomise``): the cell's [randomise] ranges, each
# [min, max] and drawn uniformly per sample, where the file gives none
RANDOMISE = {
    "light_shift_m": (-0.3, 0.3),  # added to each light's x and to its y
    "light_lift_m": (-0.2, 0.2),  # added to each light's z
    "intensity_scale": (0.5, 1.5),  # each light's and the ambient's intensity times this
    "spectra": ("blackbody", "daylight", "FL11", "LED-B3"),  # one for the sample's lights
    "temperature_k": (2700.0, 6500.0),  # of a blackbody or daylight spectrum drawn
    "table_lightness": (-8.0, 8.0),  # CIE L* added to the table's colour
    "table_chroma": (0.0, 6.0),  # CIE C* of a tint of random hue added to it
    "texture_patterns": ("speckle", "wood", "brushed"),
    "texture_scale_mm": (2.0, 8.0),
    "texture_contrast": (0.0, 0.06),
    "wear_amount": (0.0, 0.1),
    "wear_contrast": (-0.12, 0.04),
    "wear_scale_mm": (30.0, 90.0),
    "head_shift_mm": (-3.0, 3.0),  # each sensor head's position, per axis
    "head_aim_mm": (-5.0, 5.0),  # the point it looks at, per axis (5 mm at 1 m: 0.3 deg)
}
