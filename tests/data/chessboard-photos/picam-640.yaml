# The chessboard of picam-640/: 8 x 8 squares (7 x 7 inner corners) printed on paper. The
# square size is not known; it only scales the board poses, not the intrinsics.
target_type: chessboard
targetCols: 7
targetRows: 7
rowSpacingMeters: 0.0254
colSpacingMeters: 0.0254
