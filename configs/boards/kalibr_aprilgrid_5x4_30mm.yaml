# A small Kalibr-style AprilGrid for tank-sized volumes (page 245 x 220 mm, fits A3). Keys:
# docs/calibration.md.
target_type: aprilgrid
tagCols: 5        # tags per row
tagRows: 4        # tags per column
tagSize: 0.030    # side of a tag's outer black square (2-module border included), metres
tagSpacing: 0.25  # gap between tags / tagSize
family: tag36h11
first_id: 0
