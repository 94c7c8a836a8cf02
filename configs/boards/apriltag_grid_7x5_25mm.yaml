# Our AprilTag grid: standard tag36h11 tags (each with its white margin), one tag size apart, so
# that every tag corner lies on one uniform 14 x 10 grid with a 25 mm pitch (mrcal's board model
# applies). Detected with libapriltag. The page (370 x 282 mm) fits A3. Keys: docs/calibration.md.
target_type: apriltag_grid
tagCols: 7        # tags per row
tagRows: 5        # tags per column
tagSize: 0.025    # side of a tag's black square, metres: measure it on the print
tagSpacing: 1.0   # gap between tags / tagSize (must be 1.0 for apriltag_grid)
family: tag36h11
first_id: 0       # id of the bottom-left tag; ids run left to right, then up
