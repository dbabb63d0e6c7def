/PROG  HRMP_START
/ATTR
COMMENT		= "start HRMP servers";
DEFAULT_GROUP	= *,*,*,*,*;
/MN
   1:  ! starts the HRMP KAREL servers ;
   2:  RUN HRMP_CMD ;
   3:  RUN HRMP_STRM ;
   4:  RUN HRMP_ABRT ;
/POS
/END
