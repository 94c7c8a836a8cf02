# The chessboard of lifecam-1280/: 11 x 11 squares (10 x 10 inner corners) shown on a phone
# screen. The square size is not known (PhotonVision calibrates it as 1 inch); it only scales the
# board poses, not the intrinsics.
target_type: chessboard
targetCols: 10
targetRows: 10
rowSpacingMeters: 0.0254
colSpacingMeters: 0.0254
