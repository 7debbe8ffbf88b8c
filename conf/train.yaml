# mvgnn-train: train one module (model=mmg | crg | ...) on a data group (default: synthetic
# scenes through the Shelf rig). Every group can be swapped on the command line, e.g.
#   mvgnn-train model=crg data=synthetic_campus trainer.max_epochs=5
#   mvgnn-train -m model.net.hidden_channels=32,64    (a multirun sweep)
#   mvgnn-train stages=[mmg,crg,prg]                  (all three, one after the other)
#   mvgnn-train experiment=shipped_modules            (retrain the shipped modules)
#   mvgnn-train experiment=realtime_modules           (retrain the realtime chains', 2 at once)
defaults:
  - _self_
  - data: synthetic_shelf   # the training scenes (conf/data/)
  - model: mmg              # the module trained (conf/model/)
  - callbacks: default      # checkpoints and progress (conf/callbacks/)
  - logger: csv             # where the metrics go (conf/logger/)
  - trainer: cpu            # Lightning's Trainer settings (conf/trainer/)
  - paths: default          # where a run writes (conf/paths/)
  - hydra: default
  - experiment: null        # a named setting of several keys (conf/experiment/)

task_name: train   # names the run directory: outputs/<task_name>/<date>/<time>
torch_threads: 1   # intra-op threads; the graphs are small, so one is fastest (null: torch's default)
seed: 0            # seeds torch, numpy and python (Lightning's seed_everything); null: unseeded
train: true        # run Trainer.fit
test: false        # then Trainer.test on the data group's test set, with the best checkpoint
ckpt_path: null    # resume from this checkpoint
curves: true       # draw <output_dir>/training_curves.png from the CSV log (logger=csv or tensorboard)
stages: null       # e.g. [mmg,crg,prg]: train these model configs one after the other, each
                   # into <output_dir>/<stage>/ (the other overrides apply to every stage)
stage_overrides: null  # per stage, its own overrides, e.g. "{mmg: [trainer.max_epochs=10]}"
stage_jobs: 1      # stages trained at once, each in its own process with torch_threads threads
                   # (2 on 2 cores; a stage's console output then goes to <stage>/console.log)
