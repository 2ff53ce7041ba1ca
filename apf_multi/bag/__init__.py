"""rosbag2 (MCAP) bags of runs: writer, message serialization, headless bags, repair.

Submodules import their heavy dependencies (rosbags, mcap) themselves; importing this
package is cheap.
"""
