//! ROS 2 (Humble) message definitions as MCAP `ros2msg` schema texts (`formats.md` §1.1): the
//! top-level definition, then each dependency once, after a line of 80 `=` and `MSG: pkg/Type`,
//! with `builtin_interfaces/Time` and `Duration` included. The same text `rosbags`
//! `generate_msgdef(typename, ros_version=2)` produces, without comments.

macro_rules! sep {
    () => {
        "================================================================================\n"
    };
}

macro_rules! time_def {
    () => {
        concat!(
            sep!(),
            "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
        )
    };
}

macro_rules! header_def {
    () => {
        concat!(
            sep!(),
            "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n",
            time_def!()
        )
    };
}

macro_rules! point_def {
    () => {
        concat!(
            sep!(),
            "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
        )
    };
}

macro_rules! quaternion_def {
    () => {
        concat!(
            sep!(),
            "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
        )
    };
}

macro_rules! vector3_def {
    () => {
        concat!(
            sep!(),
            "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
        )
    };
}

macro_rules! pose_def {
    () => {
        concat!(
            sep!(),
            "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
            point_def!(),
            quaternion_def!()
        )
    };
}

/// `sensor_msgs/msg/LaserScan`.
pub const LASER_SCAN: &str = concat!(
    "std_msgs/Header header\n",
    "float32 angle_min\n",
    "float32 angle_max\n",
    "float32 angle_increment\n",
    "float32 time_increment\n",
    "float32 scan_time\n",
    "float32 range_min\n",
    "float32 range_max\n",
    "float32[] ranges\n",
    "float32[] intensities\n",
    header_def!()
);

/// `nav_msgs/msg/Odometry`.
pub const ODOMETRY: &str = concat!(
    "std_msgs/Header header\n",
    "string child_frame_id\n",
    "geometry_msgs/PoseWithCovariance pose\n",
    "geometry_msgs/TwistWithCovariance twist\n",
    header_def!(),
    sep!(),
    "MSG: geometry_msgs/PoseWithCovariance\ngeometry_msgs/Pose pose\nfloat64[36] covariance\n",
    pose_def!(),
    sep!(),
    "MSG: geometry_msgs/TwistWithCovariance\ngeometry_msgs/Twist twist\nfloat64[36] covariance\n",
    sep!(),
    "MSG: geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    vector3_def!()
);

/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: &str = concat!(
    "geometry_msgs/TransformStamped[] transforms\n",
    sep!(),
    "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n",
    "geometry_msgs/Transform transform\n",
    header_def!(),
    sep!(),
    "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\n",
    "geometry_msgs/Quaternion rotation\n",
    vector3_def!(),
    quaternion_def!()
);

/// `nav_msgs/msg/Path`.
pub const PATH: &str = concat!(
    "std_msgs/Header header\n",
    "geometry_msgs/PoseStamped[] poses\n",
    header_def!(),
    sep!(),
    "MSG: geometry_msgs/PoseStamped\nstd_msgs/Header header\ngeometry_msgs/Pose pose\n",
    pose_def!()
);

/// `nav_msgs/msg/OccupancyGrid`.
pub const OCCUPANCY_GRID: &str = concat!(
    "std_msgs/Header header\n",
    "nav_msgs/MapMetaData info\n",
    "int8[] data\n",
    header_def!(),
    sep!(),
    "MSG: nav_msgs/MapMetaData\nbuiltin_interfaces/Time map_load_time\nfloat32 resolution\n",
    "uint32 width\nuint32 height\ngeometry_msgs/Pose origin\n",
    pose_def!()
);

/// `visualization_msgs/msg/MarkerArray`, with the Humble `Marker` (texture and mesh fields).
pub const MARKER_ARRAY: &str = concat!(
    "visualization_msgs/Marker[] markers\n",
    sep!(),
    "MSG: visualization_msgs/Marker\n",
    "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n",
    "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n",
    "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n",
    "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n",
    "std_msgs/Header header\n",
    "string ns\n",
    "int32 id\n",
    "int32 type\n",
    "int32 action\n",
    "geometry_msgs/Pose pose\n",
    "geometry_msgs/Vector3 scale\n",
    "std_msgs/ColorRGBA color\n",
    "builtin_interfaces/Duration lifetime\n",
    "bool frame_locked\n",
    "geometry_msgs/Point[] points\n",
    "std_msgs/ColorRGBA[] colors\n",
    "string texture_resource\n",
    "sensor_msgs/CompressedImage texture\n",
    "visualization_msgs/UVCoordinate[] uv_coordinates\n",
    "string text\n",
    "string mesh_resource\n",
    "visualization_msgs/MeshFile mesh_file\n",
    "bool mesh_use_embedded_materials\n",
    header_def!(),
    pose_def!(),
    vector3_def!(),
    sep!(),
    "MSG: std_msgs/ColorRGBA\nfloat32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    sep!(),
    "MSG: builtin_interfaces/Duration\nint32 sec\nuint32 nanosec\n",
    sep!(),
    "MSG: sensor_msgs/CompressedImage\nstd_msgs/Header header\nstring format\nuint8[] data\n",
    sep!(),
    "MSG: visualization_msgs/UVCoordinate\nfloat32 u\nfloat32 v\n",
    sep!(),
    "MSG: visualization_msgs/MeshFile\nstring filename\nuint8[] data\n"
);

/// ROS 2 type name and schema text of each message the writer emits.
pub const ALL: [(&str, &str); 6] = [
    ("sensor_msgs/msg/LaserScan", LASER_SCAN),
    ("nav_msgs/msg/Odometry", ODOMETRY),
    ("tf2_msgs/msg/TFMessage", TF_MESSAGE),
    ("nav_msgs/msg/Path", PATH),
    ("nav_msgs/msg/OccupancyGrid", OCCUPANCY_GRID),
    ("visualization_msgs/msg/MarkerArray", MARKER_ARRAY),
];
