# Kalibr's AprilGrid as Kalibr's own example target (6 x 6 tags of 88 mm, gaps of 0.3 tagSize,
# black squares in the gap crossings). libapriltag cannot detect it; TomoFluid uses OpenCV's aruco
# (DICT_APRILTAG_36h11, 2-bit border). Needs an A0 print. Keys: docs/calibration.md.
target_type: aprilgrid
tagCols: 6        # tags per row
tagRows: 6        # tags per column
tagSize: 0.088    # side of a tag's outer black square (2-module border included), metres
tagSpacing: 0.3   # gap between tags / tagSize (any value > 0)
family: tag36h11
first_id: 0
