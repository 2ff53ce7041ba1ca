"""rosbag2 (MCAP) bags of runs, in layers (rosbags' shape):

* :mod:`~apf_multi.bag.writer` - the bag writer (chunks bounded in time), metadata.yaml;
* :mod:`~apf_multi.bag.messages` - bytes of this package's messages for bags (the wire
  layer, plus the MarkerArray via rosbags' typestore, the package's one typestore);
* :mod:`~apf_multi.bag.headless` - a headless run as a bag;
* :mod:`~apf_multi.bag.sources` - reading: storage classes behind one ``Source``
  protocol (the fast MCAP path, the generic rosbags path);
* :mod:`~apf_multi.bag.decode` - raw batches to arrays with the wire layer's decoders;
* :mod:`~apf_multi.bag.run` - the run rebuilt from a bag, with where each input came from;
* :mod:`~apf_multi.bag.analysis` - summary and plots of bags (typed; no printing);
* :mod:`~apf_multi.bag.repair` - a bag cut short by SIGKILL made readable again;
* :mod:`~apf_multi.bag.plots` - the paper's figures for any run.

Submodules import their heavy dependencies (rosbags, mcap) themselves; importing this
package is cheap.
"""
