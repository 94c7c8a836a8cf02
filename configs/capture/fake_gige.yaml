# Capture rig file: one Aravis fake GigE Vision camera on loopback, software-triggered.
# Start the camera first:   arv-fake-gv-camera-0.8 -i 127.0.0.1
# Record:                   tomofluid capture record --config configs/capture/fake_gige.yaml --out rec
# Flags given on the command line override these values (e.g. --frames 500, --seconds 10,
# --trigger free_run, --width 1024). Every key is explained in docs/formats.md
# ("Capture rig file"); unknown keys and missing required keys are errors.

recording:                 # what applies to the whole recording
  trigger: software        # required. software: the recorder fires every camera once per group
                           # (groups aligned by trigger); free_run: cameras run at frame_rate_hz
                           # (groups matched by host timestamp); hardware: an external trigger
                           # on each camera's trigger_source (groups aligned by frame index)
  trigger_rate_hz: 20.0    # software: groups per second at most (0 = as fast as every camera
                           # delivers; Aravis's fake samples its trigger at 25 Hz).
                           # hardware: the trigger box's rate, written to recording.yaml
  frames: 100              # length in frame groups; or `seconds: 10` instead (not both)
  ring_seconds: 0.5        # recorder ring per camera, in seconds of frames (at least 16 slots);
                           # it absorbs disk stalls, so keep it well over 50 ms
  ring_max_mb: 512         # upper bound of one camera's ring, MiB (slots are reduced to fit)
  timestamps: host         # index.csv timestamp_ns: host (CLOCK_REALTIME at buffer completion,
                           # comparable across cameras) | device (the camera's clock)
  storage: raw             # raw: frames.raw per camera, written in large aligned O_DIRECT
                           # blocks (what keeps up with fast cameras); tiff: a TIFF per frame.
                           # `tomofluid capture export rec --out rec_tiff` converts raw to TIFF
  skip_incomplete: false   # false: write buffers with missing packets flagged incomplete;
                           # true: skip them (either way they are counted)
  group_timeout_ms: 2000   # software: wait this long for a camera's frame of a group
  stall_timeout_ms: 5000   # free run / hardware: give up on a camera silent this long

cameras:                   # required: one entry per camera
  - id: 127.0.0.1          # required: as `tomofluid capture list` shows it (an IPv4 address,
                           # an Aravis device id, Fake_1, or /dev/video0)
    name: cam0             # recording folder name = the rig.yaml camera name recon looks for
    pixel_format: Mono8    # required: GenICam pixel format (Mono8, or Mono10/12/14/16 unpacked)
    offset_x: 0            # region of interest in sensor pixels
    offset_y: 0
    width: 512             # 0 = as wide as the sensor allows from offset_x
    height: 512            # 0 = as high as the sensor allows from offset_y
    exposure_us: null      # exposure time, microseconds; null or absent keeps the camera's
    gain: null             # in the camera's Gain unit (usually dB); null keeps the camera's
    frame_rate_hz: 100.0   # free-run rate, Hz (ignored by a software or hardware trigger)
    trigger_source: Line1  # hardware trigger input (GenICam TriggerSource)
    packet_size: 0         # GigE Vision stream packet size, bytes (0 = negotiated)
    buffers: 32            # backend buffers; more ride out longer stalls of the grab thread
