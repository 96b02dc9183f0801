"""dyngrasp_env: Gymnasium environments on MuJoCo for dynamic catching and grasping."""
