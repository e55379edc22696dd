"""Human skeletons: profiles (which joint plays which role), rig detection, the skeleton adapter."""
