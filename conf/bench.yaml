# mvgnn-bench: batch-1 latency of every stage of the chain, per number of people, with the
# machine and thread count; CRG queries per frame, memory peak, FLOPs against the machine's
# matmul rate, the VoxelPose-style volumetric person detector timed in the same run, and the
# scaling in people and in the size of the capture space. Writes bench.json (+ bench.md and
# scaling PNGs) into the run directory.
#   mvgnn-bench
#   mvgnn-bench people=[1,4] repeats=5 space_sizes=[]          (a quick look)
#   mvgnn-bench volumetric_detector=DET.ckpt                   (another trained detector)
defaults:
  - _self_
  - pipeline_defaults
  - pipeline: default      # the default chain (conf/pipeline/default.yaml); pipeline=realtime:
                           # without the ray-pair seeds
  - paths: default         # where a run writes (conf/paths/)
  - hydra: default

task_name: bench         # names the run directory: outputs/<task_name>/<date>/<time>
rig: shelf               # a shipped rig name or a calibration file (5 views: the Shelf rig)
rig_image_size: null     # [width, height] px of every camera, for calibrations that lack it (VoxelPose)
people: [1, 2, 4, 8, 16, 30]   # people per synthetic scene: the chain is timed at each count
scenes: 3                # synthetic scenes per people count (different layouts)
repeats: 10              # timed runs of each stage per scene, after the warm-up
warmup: 2                # untimed runs of each stage per scene, before the timed ones
seed: 0                  # seeds torch and the synthetic scenes
space_people: 4          # the people of the space-size scaling
space_sizes: [8000, 16000, 32000, 64000, 100000]   # mm on a side (x and y; z stays 2000)
voxel_mm: 100.0          # the detector's voxel there (VoxelPose: 80 x 80 x 20 over 8 x 8 x 2 m)
volumetric_detector: shipped     # a VolumetricPersonDetector checkpoint; shipped: the packaged one
                                 # (33 min of crop training); untrained: the default config's
                                 # network (same cost, no accuracy); null: skip it
volumetric_max_voxels: 3000000   # larger grids are not run (reported as skipped)
volumetric_repeats: 3    # timed runs of the detector (seconds a frame here; after one warm-up)
accuracy_scenes: 100     # synthetic test scenes (1-5 people) for both detectors' centre accuracy (0: skip)
real_accuracy: true      # also on the 301 real Shelf test frames ($MVGNN_DATA; skipped, with the
                         # reason, where the data is absent; false: skip)
real_frames: null        # the first N of those frames (null: all 301)
matmul_size: 2048        # the square fp32 torch.mm that measures the machine's rate
flops: true              # count each stage's FLOPs (torch.utils.flop_counter)
torch_threads: 1         # intra-op threads (null: torch's default)
