# Recordings from other instruments: force–displacement CSV exports parsed into N, mm and s.
target_sources(metabench_analysis PRIVATE
  recording/recording_csv.cpp
)
