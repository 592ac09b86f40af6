"""Active recognition (method A.3): hypotheses across views, next-best-view planning, the episode
engine, offline episodes and bag replay. ROS-free: numpy in, plain results out."""
