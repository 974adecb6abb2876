# Rooms already on disk as .npz (the format `python -m src.data rooms` writes), e.g. your own
# scans converted to points/instance/semantic arrays. Merged over _base.yaml.
name: npz
kind: npz
root: null                 # folder with train/ val/ test/ subfolders of .npz rooms
