# Dask settings for workers that run cellshape Monte Carlo samples (the ones the local
# cluster of `cellshape montecarlo` uses: cellshape/montecarlo/execution.py,
# LOCAL_WORKER_CONFIG).  For a cluster of your own, start each worker with this
# directory as its Dask configuration:
#
#     DASK_CONFIG=docs/dask dask worker ADDRESS --nthreads 1
#
# profile.enabled: Dask's statistical profiler keeps ~100 MB of call trees a worker
#   over a long run.
# MALLOC_TRIM_THRESHOLD_: null leaves out the variable Dask's nanny sets by default
#   (65536), which makes glibc map and fault in every array above 128 KB afresh: ~22%
#   of a worker's time in the kernel, 1.27x the wall time of a Monte Carlo.
distributed:
  worker:
    profile:
      enabled: false
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null
