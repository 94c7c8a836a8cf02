# Capture rig file: two Aravis fake GigE Vision cameras, free-running, grouped by timestamp.
# A second fake needs a second loopback address (as root):
#   ip addr add 127.0.0.2/8 dev lo
#   arv-fake-gv-camera-0.8 -i 127.0.0.1 -s TF01 &  arv-fake-gv-camera-0.8 -i 127.0.0.2 -s TF02 &
# Record:  tomofluid capture record --config configs/capture/two_fakes.yaml --out rec --seconds 5
# Keys as in fake_gige.yaml (every key: docs/formats.md, "Capture rig file"); absent optional
# keys keep their defaults.

recording:
  trigger: free_run        # each camera at its frame_rate_hz; a frame group is the frames whose
                           # host timestamps fall in one frame period (a camera that starts late
                           # joins at its group; the groups before it are incomplete)
  frames: 200              # or `seconds: 5`
  timestamps: host         # host clock: comparable across the two cameras

cameras:
  - id: 127.0.0.1
    name: left
    pixel_format: Mono8
    width: 256
    height: 256
    frame_rate_hz: 50.0
  - id: 127.0.0.2
    name: right
    pixel_format: Mono8
    width: 256
    height: 256
    frame_rate_hz: 50.0
