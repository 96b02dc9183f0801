# How dyngrasp_eval.parallel cuts a run's seeds into shards and retries the shards of a worker that died.
# A shard is a block of consecutive seeds that one worker runs and returns at once: smaller shards move
# the progress bar more often and lose less work when a worker dies; larger ones cost less pickling and
# scheduling per episode (an expert episode is ~13 ms of work: benchmarks/results/demo_throughput.txt).
shards_per_worker: 8     # aim for this many shards per worker over the run ...
max_shard: 64            # ... with at most this many seeds in one shard
in_flight_per_worker: 2  # shards handed out ahead per worker (Ray): one running, one queued
max_retries: 3           # a shard whose worker died this many times more ends the run with an error
